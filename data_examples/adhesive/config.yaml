# Adhesive-tip session: 3 curves, simulated by data_examples/make_examples.py (truth: sigma = 0.2 mN/m,
# w = 0.35 mJ/m^2, kappa = 80 zJ, R_pore 60 nm, tip 20 nm, k_c 0.02 N/m; see the .json sidecars).
# Run:  nanodrum analyze data_examples/adhesive/config.yaml   -> data_examples/adhesive/report/report.html
reader:                       # columns of the simulated text files (pipeline.io_text)
  height_column: height_nm
  height_unit: nm
  signal_column: deflection_V
  signal_unit: V
  segment_column: segment
  time_column: time_s
  time_unit: s
  delimiter: ","
inputs:
  - name: pore60
    files: curves/*.csv
    pore_radius_m: 60 nm
    tip_radius_m: 20 nm
    calibration: {spring_constant_N_per_m: 0.02, sensitivity_m_per_V: 50 nm/V}
fits:
  - name: adhesive             # sigma and w shared by the 3 curves (kappa fixed), approach + retraction
    strategy: adhesive_tip
    adhesive_fit: joint          # one fit of all curves, each with its own contact height and force offset
                                 # (per_curve: one fit per curve, combined by a weighted mean)
    adhesion: auto               # fit w only when the pull-off is significant (Z > 5); else the w = 0 theory
    bending_rigidity_J: 80 zJ
    start_tension_N_per_m: 0.3 mN/m    # rough start values (50 % and 30 % off the truth); remove both to let
    start_adhesion_J_per_m2: 0.25 mJ/m^2   # the fit search a (sigma, w) grid on one curve first (~3x slower)
output:
  folder: report

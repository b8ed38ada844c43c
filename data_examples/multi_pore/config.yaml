# Multi-pore session: 3 pore radii x 4 curves, simulated by data_examples/make_examples.py
# (truth: sigma = 1.1 mN/m, kappa = 1e-19 J, tip 20 nm, linear theory; see the .json sidecars).
# Run:  nanodrum analyze data_examples/multi_pore/config.yaml   -> data_examples/multi_pore/report/report.html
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
    files: pore060/*.csv
    pore_radius_m: 60 nm
    tip_radius_m: 20 nm
    calibration: {spring_constant_N_per_m: 0.01, sensitivity_m_per_V: 50 nm/V}
  - name: pore90
    files: pore090/*.csv
    pore_radius_m: 90 nm
    tip_radius_m: 20 nm
    calibration: {spring_constant_N_per_m: 0.01, sensitivity_m_per_V: 50 nm/V}
  - name: pore150
    files: pore150/*.csv
    pore_radius_m: 150 nm
    tip_radius_m: 20 nm
    calibration: {spring_constant_N_per_m: 0.01, sensitivity_m_per_V: 50 nm/V}
fits:
  - name: global               # sigma and kappa shared by all curves, one contact offset per curve
    strategy: multi_pore
    model: linear              # the data were simulated with the linear theory
  - name: sigma_kappa_fixed    # each curve alone, kappa fixed; combined by a weighted mean
    strategy: tension
    bending_rigidity_J: 1e-19 J
    model: linear
    intervals: never
output:
  folder: report

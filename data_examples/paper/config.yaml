# The paper's experiment, one curve: R_pore = 90 nm, R_tip = 20 nm, kappa = 1e-19 J fixed, sigma fitted
# (truth: sigma = 1.1 mN/m, exact nonlinear theory; see curve.json). Made by data_examples/make_examples.py.
# Run:  nanodrum analyze data_examples/paper/config.yaml   -> data_examples/paper/report/report.html
reader:
  height_column: height_nm
  height_unit: nm
  signal_column: deflection_V
  signal_unit: V
  segment_column: segment
  time_column: time_s
  time_unit: s
  delimiter: ","
inputs:
  - name: paper
    files: curve.csv
    pore_radius_m: 90 nm
    tip_radius_m: 20 nm
    calibration: {spring_constant_N_per_m: 0.01, sensitivity_m_per_V: 50 nm/V}
fits:
  - name: sigma
    strategy: tension
    bending_rigidity_J: 1e-19 J
    model: auto                # linear, or the exact nonlinear theory when its corrections exceed the noise
output:
  folder: report

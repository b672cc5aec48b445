# The paper's robustness claim with statistics: the three laws under a lateral push of
# 0 to 2.5 kN, 20 push times each (Monte Carlo over when the push comes), on the paper's
# line (experiment_1kN.yaml: 20 mm/s, a 0.1 s push across the feed).
# engraver sweep config/sweeps/robustness.yaml   (300 runs of 5.5 s)
name: robustness
base:
  scenario: experiment_1kN.yaml
  params_files: [pd.yaml, pd_gravity.yaml, computed_torque.yaml]  # every law's gains
grid:
  controller.law: [pd, pd_gravity, computed_torque]
  scenario.disturbance.magnitude_n: [0.0, 1000.0, 1500.0, 2000.0, 2500.0]  # [N] paper: 1 kN, repeated up to 2.5 kN
random:
  samples: 20
  scenario.disturbance.start_s: {uniform: [1.5, 3.0]}  # [s] when the push comes
seed: 20261223
metrics: [recovery_time_s, peak_deviation_m, rod_force_change_peak_n, settled_tip_error_max_m,
          rod_force_peak_n]
settle_s: 1.0

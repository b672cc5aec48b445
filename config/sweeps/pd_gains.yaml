# PD with gravity compensation's gains under the paper's disturbance, as ct_gains.yaml does
# it for computed torque (the paper's circle entered from rest, ramp_in.yaml; a random
# 0..1000 N push; 7 s): Kp [N/m] x Kd [N s/m] per rod, 3 seeds each; the paper's pair
# (2000, 6000) is in the grid. The PD laws keep the paper's gains as their defaults (they
# are the paper's comparison); docs/sweeps.md shows where those sit and what the gain
# study's rule would choose. 75 runs of 7 s.
# engraver sweep config/sweeps/pd_gains.yaml, then engraver sweep report bags/sweep_pd_gains
name: pd_gains
base:
  scenario: paper_simulation.yaml
  law: pd_gravity
  params_files: [pd_gravity.yaml, sweeps/ramp_in.yaml]
grid:
  controller.pd_gravity.kp:   # [N/m] per rod
    [[2000.0, 2000.0, 2000.0], [8000.0, 8000.0, 8000.0], [32000.0, 32000.0, 32000.0],
     [128000.0, 128000.0, 128000.0], [512000.0, 512000.0, 512000.0]]
  controller.pd_gravity.kd:   # [N s/m] per rod
    [[1500.0, 1500.0, 1500.0], [3000.0, 3000.0, 3000.0], [6000.0, 6000.0, 6000.0],
     [12000.0, 12000.0, 12000.0], [24000.0, 24000.0, 24000.0]]
seeds: 3
seed: 20261224
metrics: [settled_tip_error_max_m, settled_tip_error_rms_m, tip_error_max_m, rod_force_peak_n,
          settled_rod_force_peak_n, rod_force_rate_peak_n_s, rod_rate_peak_m_s, loop_radius,
          gain_margin, delayed_gain_margin]
settle_s: 3.0

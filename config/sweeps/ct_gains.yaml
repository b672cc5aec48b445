# Computed torque's gains under the paper's disturbance (the paper's circle entered from
# rest over 1.5 s, ramp_in.yaml; a random 0..1000 N push; 7 s): Kp (1/s^2, wn = sqrt(Kp)
# rad/s) x Kd (1/s, damping Kd / (2 wn)), 3 seeds each. The sampled loop is stable for
# Kp dt / 2 < Kd < 2 / dt (docs/model.md): loop_radius says how far inside, gain_margin
# and delayed_gain_margin by what factor the gains (or the model's masses) may grow, as
# set and with every command 5 ms late. 189 runs of 7 s; docs/results.md chooses
# the defaults from them.
# engraver sweep config/sweeps/ct_gains.yaml, then engraver sweep report bags/sweep_ct_gains
name: ct_gains
base:
  scenario: paper_simulation.yaml
  law: computed_torque
  params_files: [computed_torque.yaml, sweeps/ramp_in.yaml]
grid:
  controller.computed_torque.kp:   # [1/s^2] per rod: wn = 31.6 .. 253 rad/s
    [[1000.0, 1000.0, 1000.0], [2000.0, 2000.0, 2000.0], [4000.0, 4000.0, 4000.0],
     [8000.0, 8000.0, 8000.0], [16000.0, 16000.0, 16000.0], [32000.0, 32000.0, 32000.0],
     [64000.0, 64000.0, 64000.0]]
  controller.computed_torque.kd:   # [1/s] per rod
    [[40.0, 40.0, 40.0], [63.2, 63.2, 63.2], [89.4, 89.4, 89.4], [126.5, 126.5, 126.5],
     [178.9, 178.9, 178.9], [253.0, 253.0, 253.0], [357.8, 357.8, 357.8],
     [506.0, 506.0, 506.0], [715.5, 715.5, 715.5]]
seeds: 3
seed: 20261223
metrics: [settled_tip_error_max_m, settled_tip_error_rms_m, tip_error_max_m, rod_force_peak_n,
          settled_rod_force_peak_n, rod_force_rate_peak_n_s, rod_rate_peak_m_s, loop_radius,
          gain_margin, delayed_gain_margin]
settle_s: 3.0

# The paper's run, 0.6 s of it: the scenario of test/data/legacy_head_only_bag, recorded by
# engraver_ros at a741f7a (before the 5-DOF machine: joint_states of rod_1..3 only,
# tip/state a PointStamped). test_machine_graph runs it again and compares.
# Scenario: the paper's simulation (section 5): the tool tip on a 0.1 m circle 0.5 m
# below the static platform, x = 0.1 sin(2 pi t / T), y = 0.1 cos(2 pi t / T), for 7 s,
# with a random disturbance uniform in [0, 1000] N. The machine starts at home, below
# the origin, so the run starts with a 0.1 m error, as the paper's curves do.
/**:
  ros__parameters:
    scenario:
      name: legacy_head_only
      duration_s: 0.6              # [s] a short piece of the paper's run
      trajectory:
        type: circle
        radius_m: 0.1              # [m] paper
        period_s: 7.0              # [s] T, not given by the paper; choice: one turn per run
        center_m: [0.0, 0.0, -0.5] # [m] paper's "z = 0.5", read as 0.5 m below base_link
        phase_rad: 0.0             # [rad] starts at (0, 0.1) as the paper's does
      disturbance:
        type: uniform_random
        min_n: 0.0                 # [N] paper: minimum 0
        max_n: 1000.0              # [N] paper: maximum 1000
        direction: [1.0, 0.0, 0.0] # [-] horizontal, base_link x; choice (paper: not given)
        hold_s: 0.1                # [s] each draw held 0.1 s (Simulink's default sample time)
        seed: 1                    # [-] generator seed; same seed, same run

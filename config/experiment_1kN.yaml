# Scenario: the paper's experiment (section 6): computed torque, the tool tip moving at
# 20 mm/s, a horizontal disturbance force of about 1 kN. Line along x at the home depth;
# the pulse pushes across the feed (y) so the displacement sensor sees the deviation.
# The paper gives neither the pulse's duration nor its timing: 0.1 s at t = 2 s (choice).
/**:
  ros__parameters:
    scenario:
      name: experiment_1kN
      duration_s: 5.5              # [s] choice: the 0.1 m line (5.2 s with its ramps), then rest
      trajectory:
        type: line
        start_m: [0.0, 0.0, -0.5]  # [m] the home tip position
        end_m: [0.1, 0.0, -0.5]    # [m] choice
        feed_m_s: 0.02             # [m/s] paper: 20 mm/s
        accel_m_s2: 0.1            # [m/s^2] feed ramp; choice (0 = velocity step)
      disturbance:
        type: pulse
        magnitude_n: 1000.0        # [N] paper: about 1 kN (repeated at 1.5, 2, 2.5 kN)
        direction: [0.0, 1.0, 0.0] # [-] horizontal, across the feed; choice
        start_s: 2.0               # [s] choice
        duration_s: 0.1            # [s] choice

# Machine description of the 3-DOF parallel working head (SI units).
# Every node that needs the model reads these machine.* parameters; the controller's own
# model may differ from the plant's through controller.model.* (see the law files).
# Source on every line: "paper" = the study's value, "choice" = a project choice that the
# paper does not give (docs/model.md explains each one).
/**:
  ros__parameters:
    machine:
      # --- geometry ---------------------------------------------------------------------
      r1_m: 0.378                  # [m] Hooke joints B1..B3 circle radius; paper
      r2_m: 0.25                   # [m] ball joints b1..b3 circle radius; paper
      tool_length_m: 0.15          # [m] Ld, platform centre to tool tip on the axis; choice
      # --- moving platform (with spindle, tool and the chain's slider) --------------------
      platform_mass_kg: 35.0       # [kg] paper
      platform_com_offset_m: 0.05  # [m] centre of mass below the ball-joint plane; choice
      platform_inertia_kg_m2: [0.6, 0.6, 1.1]  # [kg m^2] about the COM, platform x y z; choice (disc 0.25 m)
      # --- each telescopic rod: 25 kg in total (paper), split as below -------------------
      cylinder_mass_kg: 15.0       # [kg] part on the Hooke joint Bi; choice
      cylinder_com_m: 0.12         # [m] COM distance from Bi along the rod; choice
      cylinder_inertia_kg_m2: 0.12 # [kg m^2] transverse, about its COM; choice (tube 0.3 m x 0.04 m)
      piston_mass_kg: 10.0         # [kg] part on the ball joint bi; choice
      piston_com_m: 0.12           # [m] COM distance from bi back along the rod; choice
      piston_inertia_kg_m2: 0.08   # [kg m^2] transverse, about its COM; choice (bar 0.3 m x 0.02 m)
      # --- central constraint chain: the guide turning on the Hooke joint A1 --------------
      chain_mass_kg: 0.0           # [kg] choice: the paper gives no mass, so none by default
      chain_com_m: 0.15            # [m] guide COM below A1 on the axis; choice
      chain_inertia_kg_m2: [0.05, 0.05, 0.005]  # [kg m^2] about its COM, x y z; choice
      payload_mass_kg: 0.0         # [kg] point mass at the tool tip; choice
      gravity_m_s2: 9.80665        # [m/s^2] along -Z of base_link; standard gravity
      # --- limits -------------------------------------------------------------------------
      rod_length_min_m: 0.25       # [m] shortest rod, Bi to bi; choice
      rod_length_max_m: 0.60       # [m] longest rod; choice
      zp_min_m: 0.20               # [m] shortest chain extension Zp; choice
      zp_max_m: 0.55               # [m] longest chain extension Zp; choice
      tilt_max_rad: 0.5236         # [rad] |alpha|, |beta| limit of the Hooke joint A1 (30 deg); choice
      rod_force_max_n: 10000.0     # [N] actuator force limit, either sign; choice
      external_force_max_n: 5000.0 # [N] largest push on disturbance/wrench the plant takes; choice
      end_stop_stiffness_n_m: 2000000.0 # [N/m] rod end stop beyond the stroke; choice
      end_stop_damping_n_s_m: 20000.0 # [N s/m] rod end stop damping; choice
      home_zp_m: 0.35              # [m] home pose (alpha = beta = 0, tip at z = -0.5 m); choice
      # --- NC limits: what the part-program planner may ask (docs/nc.md) -----------------
      path_velocity_max_m_s: 0.25  # [m/s] rapid (G0) speed and the cap on any feed; choice
      path_acceleration_max_m_s2: 2.0 # [m/s^2] tip acceleration, tangential and normal; choice
      path_jerk_max_m_s3: 50.0     # [m/s^3] S-curve jerk along the path; choice
      path_tolerance_m: 0.00005    # [m] G64 without P: corner blend tolerance (0.05 mm); choice
      rod_velocity_max_m_s: 0.2    # [m/s] rod rate limit, each rod (paper circle: 0.063); choice
      rod_acceleration_max_m_s2: 2.0 # [m/s^2] rod acceleration limit (paper circle: 0.060); choice
      # --- tool table (LinuxCNC-like): one entry per tool in each list, in the same order ---
      tool_numbers: [1, 2, 3]      # [-] tool numbers, as T n and G43 H n name them; choice
      tool_length_offsets_m: [0.0, 0.01, 0.025] # [m] length offsets: G43 H n adds tool n's along +Z; choice
      tool_shapes: [v_bit, v_bit, ball_end] # [-] v_bit, ball_end or flat_end; choice
      tool_diameters_m: [0.0002, 0.0001, 0.001] # [m] v_bit: flat tip (0: sharp); ball_end: ball; flat_end: cutter; choice
      tool_included_angles_rad: [1.5707963267948966, 1.0471975511965976, 0.0] # [rad] v_bit's included angle (90, 60 degrees); 0 for other shapes; choice
      tool_flutes: [2, 1, 2]       # [-] flute counts; choice
      tool_flute_lengths_m: [0.006, 0.006, 0.008] # [m] fluted length above the tip (deeper: the shank); choice
      # --- the gantry (5-DOF machine): X carriage on a ball screw, on the Y bridge on a rack ---
      kinematics: head_only        # [-] head_only (paper: gantry clamped at home) or tcp (5-axis TCP); choice
      static_platform_mass_kg: 150.0 # [kg] the head's static platform, carried by the X carriage; paper
      gantry_x_mass_kg: 40.0       # [kg] X carriage itself (not the static platform or the head's moving bodies); choice
      gantry_y_mass_kg: 90.0       # [kg] Y bridge with the X rail, screw and motor (not the carriage); choice
      gantry_x_lead_m: 0.01        # [m] X ball-screw lead (10 mm per turn); choice
      gantry_x_motor_inertia_kg_m2: 0.00005 # [kg m^2] X servo 2e-5 + 16 mm screw 3e-5 (19.7 kg reflected); choice
      gantry_y_pinion_radius_m: 0.025 # [m] Y rack pinion pitch radius; choice
      gantry_y_motor_inertia_kg_m2: 0.01 # [kg m^2] Y rotor 1e-4 via a 10:1 gearbox, at the pinion (16 kg reflected); choice
      gantry_x_viscous_n_s_m: 60.0 # [N s/m] X viscous friction; choice
      gantry_y_viscous_n_s_m: 100.0 # [N s/m] Y viscous friction; choice
      gantry_x_coulomb_n: 15.0     # [N] X Coulomb friction; choice
      gantry_y_coulomb_n: 30.0     # [N] Y Coulomb friction; choice
      gantry_coulomb_velocity_m_s: 0.001 # [m/s] Coulomb friction rises as tanh(v / this); choice
      gantry_x_force_max_n: 3000.0 # [N] X axis force limit; choice
      gantry_y_force_max_n: 4000.0 # [N] Y axis force limit; choice
      gantry_x_velocity_max_m_s: 0.5 # [m/s] X axis speed limit; choice
      gantry_y_velocity_max_m_s: 0.5 # [m/s] Y axis speed limit; choice
      gantry_x_acceleration_max_m_s2: 3.0 # [m/s^2] X acceleration the planner may command; choice
      gantry_y_acceleration_max_m_s2: 3.0 # [m/s^2] Y acceleration the planner may command; choice
      gantry_x_min_m: -0.25        # [m] X travel, lower end (500 mm, home 0 in the middle); choice
      gantry_x_max_m: 0.25         # [m] X travel, upper end; choice
      gantry_y_min_m: -0.2         # [m] Y travel, lower end (400 mm); choice
      gantry_y_max_m: 0.2          # [m] Y travel, upper end; choice

# Controller: computed torque, paper eq. 12: tau = M^(q) u + V^(q, q') q' + G^(q),
# u = q''_d + Kd e' + Kp e, so that with an exact model e'' + Kd e' + Kp e = 0.
# Gains: Kp [1/s^2], Kd [1/s]. Kp is the paper's 2000; the paper's Kd = 6000 1/s is
# unstable at a 1 kHz loop (Kd dt = 6 > 2), so Kd = 2 sqrt(Kp) = 89.44 1/s (critical
# damping, natural frequency 44.7 rad/s). See docs/model.md, "Gains".
/**:
  ros__parameters:
    controller:
      law: computed_torque         # pd | pd_gravity | computed_torque
      computed_torque:
        kp: [2000.0, 2000.0, 2000.0]   # [1/s^2] per rod; paper's number
        kd: [89.44, 89.44, 89.44]      # [1/s] per rod; critical damping (paper: 6000)
        # the gantry axes (5-DOF machine, machine.kinematics tcp): the rods' dynamics
        gantry_kp: [2000.0, 2000.0]    # [1/s^2] gantry_x, gantry_y; choice (as the rods)
        gantry_kd: [89.44, 89.44]      # [1/s] gantry_x, gantry_y; critical damping
      model:
        mass_scale: 1.0            # [-] model masses / plant masses (1.2 = 20 % heavy); default 1.0

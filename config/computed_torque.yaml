# Controller: computed torque, paper eq. 12: tau = M^(q) u + V^(q, q') q' + G^(q),
# u = q''_d + Kd e' + Kp e, so that with an exact model e'' + Kd e' + Kp e = 0.
# Gains: Kp [1/s^2], Kd [1/s]. The paper's Kp = 2000, Kd = 6000 cannot be run at a 1 kHz
# loop (Kd dt = 6 > 2: unstable; docs/model.md, "Gains"). The rods' gains are chosen by
# the gain sweep (docs/results.md, section 3c): natural frequency 89.4 rad/s, damping 0.5,
# the stiffest pair that keeps a gain margin of 2 with every command 5 ms late.
/**:
  ros__parameters:
    controller:
      law: computed_torque         # pd | pd_gravity | computed_torque
      computed_torque:
        kp: [8000.0, 8000.0, 8000.0]   # [1/s^2] per rod; the gain sweep's choice
        kd: [89.4, 89.4, 89.4]         # [1/s] per rod; the gain sweep's choice (damping 0.5)
        # the gantry axes (5-DOF machine, machine.kinematics tcp): not in the gain sweep
        gantry_kp: [2000.0, 2000.0]    # [1/s^2] gantry_x, gantry_y; choice
        gantry_kd: [89.44, 89.44]      # [1/s] gantry_x, gantry_y; critical damping
      model:
        mass_scale: 1.0            # [-] model masses / plant masses (1.2 = 20 % heavy); default 1.0

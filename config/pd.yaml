# Controller: PD in rod space, paper eq. 10: tau = Kp e + Kd e'  (e = q_d - q, rod lengths).
# Gains are the paper's numbers read as SI: Kp [N/m], Kd [N s/m]. With them the machine
# sags under its own weight by about G/Kp (docs/model.md, "Gains").
/**:
  ros__parameters:
    controller:
      law: pd                      # pd | pd_gravity | computed_torque
      pd:
        kp: [2000.0, 2000.0, 2000.0]   # [N/m] per rod; paper Kp = diag(2000)
        kd: [6000.0, 6000.0, 6000.0]   # [N s/m] per rod; paper Kd = diag(6000)
        # the gantry axes (5-DOF machine, machine.kinematics tcp; the paper has no gantry):
        # about critically damped for ~235 kg moving mass, 29 rad/s (docs/model.md, section 8)
        gantry_kp: [200000.0, 200000.0]     # [N/m] gantry_x, gantry_y; choice
        gantry_kd: [14000.0, 14000.0]       # [N s/m] gantry_x, gantry_y; choice

# Controller: PD with gravity compensation, paper eq. 11: tau = Kp e + Kd e' + G^(q).
# G^ comes from the controller's own model (controller.model.*; default: exact).
/**:
  ros__parameters:
    controller:
      law: pd_gravity              # pd | pd_gravity | computed_torque
      pd_gravity:
        kp: [2000.0, 2000.0, 2000.0]   # [N/m] per rod; paper Kp = diag(2000)
        kd: [6000.0, 6000.0, 6000.0]   # [N s/m] per rod; paper Kd = diag(6000)
        # the gantry axes (5-DOF machine, machine.kinematics tcp; the paper has no gantry):
        # about critically damped for ~235 kg moving mass, 29 rad/s (docs/model.md, section 8)
        gantry_kp: [200000.0, 200000.0]     # [N/m] gantry_x, gantry_y; choice
        gantry_kd: [14000.0, 14000.0]       # [N s/m] gantry_x, gantry_y; choice
      model:
        mass_scale: 1.0            # [-] model masses / plant masses (1.2 = 20 % heavy); default 1.0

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

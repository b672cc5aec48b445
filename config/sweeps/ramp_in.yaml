# The paper's circle entered from rest: the reference blends from the home pose into the
# circle over ramp_s (a quintic blend: no jump in position, rate or acceleration), as a
# part program's approach move would, instead of starting 0.1 m away. The computed-torque
# gain study (ct_gains.yaml) runs on it, so that the rod force and rate limits are checked
# over the whole run, the approach included.
/**:
  ros__parameters:
    scenario:
      trajectory:
        ramp_s: 1.5                # [s] blend time; choice: the rods stay below 0.2 m/s

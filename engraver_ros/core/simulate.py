"""Closed loop of the core alone (no ROS): reference -> IK -> law -> plant, in lockstep."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .control import ControlLaw, RodReference, RodState
from .cutter import CutRun
from .disturbance import Disturbance, NoDisturbance
from .integrator import Plant
from .kinematics import Kinematics
from .params import MachineParams
from .trajectory import Trajectory
from .validate import FloatArray, positive

__all__ = ['SimulationResult', 'simulate']


@dataclass(frozen=True)
class SimulationResult:
    """Samples k = 0..N-1 at t_k = k / rate_hz: the state at t_k and the command it got."""

    law: str
    rate_hz: float
    time_s: FloatArray
    """(N,) sample times [s]."""
    tip_reference: FloatArray
    """(N, 3) reference tip position [m]."""
    tip: FloatArray
    """(N, 3) true tip position [m]."""
    rod_reference: FloatArray
    """(N, 3) reference rod lengths [m]."""
    rod_lengths: FloatArray
    """(N, 3) rod lengths [m]."""
    rod_rates: FloatArray
    """(N, 3) rod rates [m/s]."""
    rod_forces: FloatArray
    """(N, 3) commanded rod forces, after the controller's saturation [N]."""
    tip_force: FloatArray
    """(N, 3) force applied at the tool tip: the disturbance's and the cut's [N]."""
    cutting_force: FloatArray | None = None
    """(N, 3) the cut's part of ``tip_force`` [N] (None: no workpiece)."""

    @property
    def tip_error(self) -> FloatArray:
        """(N, 3) reference minus true tip position [m]."""
        return self.tip_reference - self.tip

    def summary(self, settle_s: float = 0.0) -> dict[str, float]:
        """Tip error RMS and max of the norm [m] after ``settle_s``, rod force range [N]."""
        mask = self.time_s >= settle_s
        if not np.any(mask):
            raise ValueError(f'settle_s = {settle_s} s is past the end of the run')
        norm = np.linalg.norm(self.tip_error[mask], axis=1)
        return {
            'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
            'tip_error_max_m': float(np.max(norm)),
            'rod_force_min_n': float(np.min(self.rod_forces)),
            'rod_force_max_n': float(np.max(self.rod_forces)),
        }


def simulate(params: MachineParams, law: ControlLaw, trajectory: Trajectory,
             duration_s: float, rate_hz: float = 1000.0,
             disturbance: Disturbance | None = None, substeps: int = 1,
             start_pose: Any = None, cut: CutRun | None = None) -> SimulationResult:
    """Run the loop the node graph runs in lockstep, in one process.

    At step k the plant's state at t_k is measured, the reference at t_k goes through
    the inverse kinematics, the law computes the rod forces, and the plant integrates
    to t_k+1 with those forces and the disturbance at t_k held.

    Args:
        params: the plant's machine (the law carries its own model).
        law: the controller.
        trajectory: the tip reference.
        duration_s: run length [s]; N = round(duration_s * rate_hz) steps.
        rate_hz: loop rate [Hz].
        disturbance: tip force; None for none.
        substeps: RK4 substeps per period.
        start_pose: the plant's initial pose; None for home.
        cut: the workpiece's cut (its force adds to the disturbance's); None: none.

    Raises:
        WorkspaceError: the reference leaves the workspace.
        PlantDivergedError: the loop went unstable.
        CutAlarm: a cut the machine must not make (the time and program line named).
    """
    rate = positive(rate_hz, 'rate_hz')
    steps = round(positive(duration_s, 'duration_s') * rate)
    dist = disturbance if disturbance is not None else NoDisturbance()
    plant = Plant(params, 1.0 / rate, substeps=substeps, pose=start_pose)
    kin = Kinematics(params)
    shape = (steps, 3)
    out = {k: np.zeros(shape) for k in ('tip_ref', 'tip', 'rod_ref', 'rod', 'rate', 'force',
                                        'ext')}
    times = np.arange(steps) / rate
    chips = np.zeros(shape)  # the cut's force (kept with a cut only)
    for k in range(steps):
        t = float(times[k])
        ref = trajectory.sample(t)
        q_d, qd_d, qdd_d = kin.rod_motion_from_tip(ref.position, ref.velocity,
                                                  ref.acceleration)
        lengths, rates = plant.rod_state()
        forces = law.command(RodReference(q_d, qd_d, qdd_d), RodState(lengths, rates))
        ext = dist.force(t)
        if cut is not None:
            chips[k] = cut.force(k, plant.tip_position())
            ext = ext + chips[k]
        out['tip_ref'][k] = ref.position
        out['tip'][k] = plant.tip_position()  # as the plant node publishes it (tip/state)
        out['rod_ref'][k] = q_d
        out['rod'][k] = lengths
        out['rate'][k] = rates
        out['force'][k] = forces
        out['ext'][k] = ext
        plant.step(forces, ext)
    return SimulationResult(law=law.name, rate_hz=rate, time_s=times,
                            tip_reference=out['tip_ref'], tip=out['tip'],
                            rod_reference=out['rod_ref'], rod_lengths=out['rod'],
                            rod_rates=out['rate'], rod_forces=out['force'],
                            tip_force=out['ext'],
                            cutting_force=None if cut is None else chips)

"""Closed loop of the 5-DOF machine (no ROS): tool reference -> IK -> law -> plant, lockstep.

Mirrors :func:`engraver_ros.core.simulate.simulate`: at step k the plant's state at t_k is
measured, the tool reference at t_k goes through
:meth:`MachineKinematics.joint_motion_of_tool`, the law computes the five efforts and the
plant integrates to t_k+1 with them held.

Modes:

- ``tcp``: the plant is the coupled :class:`GantryPlant`; the law's five efforts drive it.
- ``head_only`` (the paper): the gantry is held at home by an ideal clamp, so the plant is
  the head's own :class:`~engraver_ros.core.integrator.Plant` (the clamped machine's
  dynamics exactly) and the rods get :meth:`MachineLaw.command_clamped` (the head's law).
  The gantry efforts the law computes are recorded but the clamp carries the gantry. With
  the same params, law gains and model this is the head-only loop bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .gantry_dynamics import GantryPlant
from .integrator import Plant
from .machine_control import MachineLaw
from .machine_kinematics import MODES, MachineKinematics
from .params import MachineParams
from .trajectory import Trajectory
from .validate import FloatArray, positive

__all__ = ['MachineSimulationResult', 'ToolSample', 'ToolTrajectory', 'simulate_machine',
           'tool_trajectory']


@dataclass(frozen=True)
class ToolSample:
    """Tool reference at one time, world frame.

    ``alpha``/``beta`` None: tcp takes 0 (vertical tool), head_only lets the tip fix the
    head's tilts (the paper). Tilt rates/accelerations None: 0 (tcp), free (head_only).
    """

    tip: Any
    """Tip position [m] (3,)."""
    tip_velocity: Any
    """Tip velocity [m/s] (3,)."""
    tip_acceleration: Any
    """Tip acceleration [m/s^2] (3,)."""
    alpha: float | None = None
    beta: float | None = None
    tilt_rates: Any = None
    """(alpha', beta') [rad/s]."""
    tilt_accelerations: Any = None
    """(alpha'', beta'') [rad/s^2]."""


#: A tool reference: time [s] -> :class:`ToolSample`.
ToolTrajectory = Callable[[float], ToolSample]


def tool_trajectory(trajectory: Trajectory) -> ToolTrajectory:
    """Adapter: a head tip :class:`Trajectory` as a tool reference with the tilts left free.

    The trajectory's points are taken in world (= base_link with the gantry at home). In
    tcp the tool is vertical; in head_only the head's tilts follow the tip (the paper).
    """
    def sample(t: float) -> ToolSample:
        ref = trajectory.sample(t)
        return ToolSample(ref.position, ref.velocity, ref.acceleration)
    return sample


@dataclass(frozen=True)
class MachineSimulationResult:
    """Samples k = 0..N-1 at t_k = k / rate_hz: the state at t_k and the command it got."""

    law: str
    mode: str
    rate_hz: float
    time_s: FloatArray
    """(N,) sample times [s]."""
    tip_reference: FloatArray
    """(N, 3) reference tip position, world [m]."""
    tilt_reference: FloatArray
    """(N, 2) reference tilts [rad]; NaN where the reference left them to the head."""
    tip: FloatArray
    """(N, 3) true tip position, world [m]."""
    tilts: FloatArray
    """(N, 2) true tilts alpha, beta [rad]."""
    joint_reference: FloatArray
    """(N, 5) reference joints (x_g, y_g, L1, L2, L3) [m]."""
    joints: FloatArray
    """(N, 5) joints [m]."""
    joint_rates: FloatArray
    """(N, 5) joint rates [m/s]."""
    efforts: FloatArray
    """(N, 5) commanded efforts after the law's saturation [N] (head_only: the gantry's are
    not applied, the clamp holds it)."""

    @property
    def tip_error(self) -> FloatArray:
        """(N, 3) reference minus true tip position [m]."""
        return self.tip_reference - self.tip

    @property
    def rod_lengths(self) -> FloatArray:
        """(N, 3) rod lengths [m]."""
        return self.joints[:, 2:]

    @property
    def rod_forces(self) -> FloatArray:
        """(N, 3) commanded rod forces [N]."""
        return self.efforts[:, 2:]

    def summary(self, settle_s: float = 0.0) -> dict[str, float]:
        """Tip error RMS and max of the norm [m] after ``settle_s``."""
        mask = self.time_s >= settle_s
        if not np.any(mask):
            raise ValueError(f'settle_s = {settle_s} s is past the end of the run')
        norm = np.linalg.norm(self.tip_error[mask], axis=1)
        return {'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
                'tip_error_max_m': float(np.max(norm))}


def simulate_machine(params: MachineParams, law: MachineLaw, tool: ToolTrajectory,
                     duration_s: float, rate_hz: float = 1000.0, mode: str = 'tcp',
                     substeps: int = 1, start_state: Any = None,
                     tool_length_extra_m: float = 0.0) -> MachineSimulationResult:
    """Run the machine's loop in lockstep, in one process.

    Args:
        params: the plant's machine (the law carries its own model).
        law: the joint-space law.
        tool: the tool reference (see :func:`tool_trajectory`).
        duration_s: run length [s]; N = round(duration_s * rate_hz) steps.
        rate_hz: loop rate [Hz].
        mode: ``'tcp'`` or ``'head_only'``.
        substeps: RK4 substeps per period.
        start_state: initial pose: tcp (x_g, y_g, alpha, beta, zp); head_only
            (alpha, beta, zp); None: home.
        tool_length_extra_m: G43 tool length added to Ld [m] (the reference's IK and the
            true tip).

    Raises:
        ValueError: unknown mode or bad arguments.
        WorkspaceError: the reference leaves the workspace (head or gantry travel).
        PlantDivergedError: the loop went unstable.
    """
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    rate = positive(rate_hz, 'rate_hz')
    steps = round(positive(duration_s, 'duration_s') * rate)
    kin = MachineKinematics(params, mode)
    ld = params.tool_length_m + tool_length_extra_m
    clamped = mode == 'head_only'
    head_plant = Plant(params, 1.0 / rate, substeps=substeps, pose=start_state) \
        if clamped else None
    plant = None if clamped else GantryPlant(params, 1.0 / rate, substeps=substeps,
                                             state=start_state)
    out = {k: np.zeros((steps, n)) for k, n in (
        ('tip_ref', 3), ('tilt_ref', 2), ('tip', 3), ('tilt', 2), ('q_ref', 5), ('q', 5),
        ('qd', 5), ('tau', 5))}
    times = np.arange(steps) / rate
    for k in range(steps):
        t = float(times[k])
        ref = tool(t)
        q_d, qd_d, qdd_d = kin.joint_motion_of_tool(
            ref.tip, ref.tip_velocity, ref.tip_acceleration, ref.alpha, ref.beta,
            ref.tilt_rates, ref.tilt_accelerations, tool_length_extra_m)
        rq, rqd, rqdd = (tuple(v.tolist()) for v in (q_d, qd_d, qdd_d))
        if head_plant is not None:
            lengths, rates = head_plant.rod_state()
            q = (0.0, 0.0, *lengths.tolist())
            qd = (0.0, 0.0, *rates.tolist())
            x_g, y_g = 0.0, 0.0
            a, b, z = head_plant.pose.tolist()
            tau = law.command_clamped(rq, rqd, rqdd, q, qd)
        else:
            assert plant is not None
            ql, qdl = plant.joint_state()
            q, qd = tuple(ql), tuple(qdl)
            x_g, y_g, a, b, z = plant.state
            tau = law.command_values(rq, rqd, rqdd, q, qd)
        r = z + ld
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        out['tip_ref'][k] = ref.tip
        out['tilt_ref'][k] = (math.nan if ref.alpha is None else ref.alpha,
                              math.nan if ref.beta is None else ref.beta)
        out['tip'][k] = (x_g - r * sb, y_g + r * sa * cb, -r * ca * cb)
        out['tilt'][k] = (a, b)
        out['q_ref'][k] = q_d
        out['q'][k] = q
        out['qd'][k] = qd
        out['tau'][k] = tau
        if head_plant is not None:
            head_plant.step(tau[2:])
        else:
            assert plant is not None
            plant.step(tau[:2], tau[2:])
    return MachineSimulationResult(
        law=law.name, mode=mode, rate_hz=rate, time_s=times, tip_reference=out['tip_ref'],
        tilt_reference=out['tilt_ref'], tip=out['tip'], tilts=out['tilt'],
        joint_reference=out['q_ref'], joints=out['q'], joint_rates=out['qd'],
        efforts=out['tau'])

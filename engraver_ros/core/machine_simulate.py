"""Closed loop of the 5-DOF machine (no ROS): tool reference -> IK -> law -> plant, lockstep.

Mirrors :func:`engraver_ros.core.simulate.simulate`: at step k the plant's state at t_k is
measured, the tool reference at t_k goes through
:meth:`MachineKinematics.joint_motion_of_tool`, the law computes the five efforts and the
plant integrates to t_k+1 with them held.

Modes:

- ``tcp``: the plant is the coupled :class:`GantryPlant`; the law's five efforts drive it.
- ``head_only`` (the paper): the gantry is held at home by an ideal clamp, so the plant is
  the head's own :class:`~engraver_ros.core.integrator.Plant` (the clamped machine's
  dynamics exactly, :class:`~engraver_ros.core.machine_plant.ClampedPlant`) and the rods
  get :meth:`MachineLaw.command_clamped` (the head's law; 0 on the clamped gantry). With
  the same params, law gains and model this is the head-only loop bit for bit.

The plant is :func:`~engraver_ros.core.machine_plant.make_machine_plant`'s, as in the
plant simulator node. A reference's tilts pass the quaternion that tip/reference carries
(:func:`~engraver_ros.core.machine_kinematics.tool_quaternion` and back), so that the
graph and this loop compute the same floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .cutter import CutRun
from .disturbance import Disturbance
from .machine_control import MachineLaw
from .machine_kinematics import (
    MODES,
    MachineKinematics,
    cut_axis,
    tilts_of_quaternion,
    tool_quaternion,
)
from .machine_plant import make_machine_plant
from .params import MachineParams
from .trajectory import Trajectory
from .validate import FloatArray, positive

__all__ = ['MachineSimulationResult', 'ToolSample', 'ToolTrajectory', 'reference_tilts',
           'simulate_machine', 'tool_axis_angle', 'tool_trajectory']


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
    """(N, 5) commanded efforts after the law's saturation [N] (head_only: 0 on the
    clamped gantry)."""
    applied_force: FloatArray | None = None
    """(N, 3) force applied at the tool tip, world: the disturbance's and the cut's [N]."""
    cutting_force: FloatArray | None = None
    """(N, 3) the cut's part of ``applied_force`` [N] (None: no workpiece)."""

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
        """Tip error RMS and max of the norm [m] after ``settle_s``; tool-axis angle error
        RMS and max [rad] after it where the reference gives tilts (else NaN); rod and
        gantry force ranges over the run [N]."""
        mask = self.time_s >= settle_s
        if not np.any(mask):
            raise ValueError(f'settle_s = {settle_s} s is past the end of the run')
        norm = np.linalg.norm(self.tip_error[mask], axis=1)
        given = mask & np.all(np.isfinite(self.tilt_reference), axis=1)
        angle = tool_axis_angle(self.tilt_reference[given], self.tilts[given])
        return {'tip_error_rms_m': float(np.sqrt(np.mean(norm ** 2))),
                'tip_error_max_m': float(np.max(norm)),
                'tool_axis_error_rms_rad': float(np.sqrt(np.mean(angle ** 2)))
                if angle.size else math.nan,
                'tool_axis_error_max_rad': float(np.max(angle)) if angle.size else math.nan,
                'rod_force_min_n': float(np.min(self.rod_forces)),
                'rod_force_max_n': float(np.max(self.rod_forces)),
                'gantry_force_min_n': float(np.min(self.efforts[:, :2])),
                'gantry_force_max_n': float(np.max(self.efforts[:, :2]))}


def tool_axis_angle(tilts_a: Any, tilts_b: Any) -> FloatArray:
    """Angle [rad] between the tool axes n = Rx(alpha) Ry(beta) ez of two (N, 2) tilt arrays.

    Computed as 2 asin(|n_a - n_b| / 2), accurate for small angles (arccos of the dot
    product is not).
    """
    a, b = np.asarray(tilts_a, float).reshape(-1, 2), np.asarray(tilts_b, float).reshape(-1, 2)

    def axis(t: FloatArray) -> FloatArray:
        sa, ca, sb, cb = np.sin(t[:, 0]), np.cos(t[:, 0]), np.sin(t[:, 1]), np.cos(t[:, 1])
        return np.stack([sb, -sa * cb, ca * cb], axis=1)

    chord = np.linalg.norm(axis(a) - axis(b), axis=1)
    return np.asarray(2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)))


def _vec5(v: list[float]) -> tuple[float, float, float, float, float]:
    return (v[0], v[1], v[2], v[3], v[4])


def reference_tilts(alpha: float | None, beta: float | None
                    ) -> tuple[float | None, float | None]:
    """The tilts [rad] as they reach the IK through tip/reference's quaternion (None: free).

    Raises:
        ValueError: only one of the two is given.
    """
    if alpha is None and beta is None:
        return None, None
    if alpha is None or beta is None:
        raise ValueError(f'give both tilts or neither, got alpha {alpha}, beta {beta}')
    return tilts_of_quaternion(*tool_quaternion(alpha, beta))


def simulate_machine(params: MachineParams, law: MachineLaw, tool: ToolTrajectory,
                     duration_s: float, rate_hz: float = 1000.0, mode: str = 'tcp',
                     substeps: int = 1, start_state: Any = None,
                     tool_length_extra_m: float = 0.0,
                     disturbance: Disturbance | None = None,
                     cut: CutRun | None = None) -> MachineSimulationResult:
    """Run the machine's loop in lockstep, in one process.

    Args:
        params: the plant's machine (the law carries its own model).
        law: the joint-space law.
        tool: the tool reference (see :func:`tool_trajectory`).
        duration_s: run length [s]; N = round(duration_s * rate_hz) steps.
        rate_hz: loop rate [Hz].
        mode: ``'tcp'`` or ``'head_only'``.
        substeps: RK4 substeps per period.
        start_state: initial pose: tcp (x_g, y_g, alpha, beta, zp) or the head's three;
            head_only (alpha, beta, zp); None: home.
        tool_length_extra_m: G43 tool length added to Ld in the reference's IK [m].
        disturbance: force at the tool tip [N, world axes] held over each period (None:
            none).
        cut: the workpiece's cut (its force adds to the disturbance's); None: none.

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
    clamped = mode == 'head_only'
    plant = make_machine_plant(params, 1.0 / rate, substeps=substeps, pose=start_state,
                               mode=mode)
    out = {k: np.zeros((steps, n)) for k, n in (
        ('tip_ref', 3), ('tilt_ref', 2), ('tip', 3), ('tilt', 2), ('q_ref', 5), ('q', 5),
        ('qd', 5), ('tau', 5), ('ext', 3), ('chip', 3))}
    times = np.arange(steps) / rate
    command = law.command_clamped if clamped else law.command_values
    for k in range(steps):
        t = float(times[k])
        ref = tool(t)
        alpha, beta = reference_tilts(ref.alpha, ref.beta)
        q_d, qd_d, qdd_d = kin.joint_motion_of_tool(
            ref.tip, ref.tip_velocity, ref.tip_acceleration, alpha, beta,
            ref.tilt_rates, ref.tilt_accelerations, tool_length_extra_m)
        rq, rqd, rqdd = (_vec5(v.tolist()) for v in (q_d, qd_d, qdd_d))
        ql, qdl = plant.joint_state_values()
        q, qd = _vec5(ql), _vec5(qdl)
        tau = command(rq, rqd, rqdd, q, qd)
        tip, a, b = plant.tool_pose_values()
        out['tip_ref'][k] = ref.tip
        out['tilt_ref'][k] = (math.nan if alpha is None else alpha,
                              math.nan if beta is None else beta)
        out['tip'][k] = tip
        out['tilt'][k] = (a, b)
        out['q_ref'][k] = q_d
        out['q'][k] = q
        out['qd'][k] = qd
        out['tau'][k] = tau
        force = (0.0, 0.0, 0.0) if disturbance is None else \
            tuple(disturbance.force(t).tolist())
        if cut is not None:  # tcp: the tool's true axis; head_only: taken vertical
            chip = cut.force(k, tip, cut_axis(a, b) if mode == 'tcp' else None)
            out['chip'][k] = chip
            force = (force[0] + chip[0], force[1] + chip[1], force[2] + chip[2])
        out['ext'][k] = force
        plant.step(tau, force)
    return MachineSimulationResult(
        law=law.name, mode=mode, rate_hz=rate, time_s=times, tip_reference=out['tip_ref'],
        tilt_reference=out['tilt_ref'], tip=out['tip'], tilts=out['tilt'],
        joint_reference=out['q_ref'], joints=out['q'], joint_rates=out['qd'],
        efforts=out['tau'], applied_force=out['ext'],
        cutting_force=None if cut is None else out['chip'])

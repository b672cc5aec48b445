"""Bounds: each primitive's largest speed, acceleration and jerk of the path parameter
within the path limits and every joint's limits (through the IK, vectorised over all
primitives), and the workspace at the same samples."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..core.params import MachineParams
from ..core.validate import FloatArray
from .geometry import Arc, Line, Primitive, Still, eval_arcs, eval_lines
from .joints import JointModel

__all__ = ['FD_STEP_M', 'ROD_MARGIN', 'SAMPLE_STEP_M', 'SAMPLE_STEP_RAD', 'IntArray',
           'SampleKinds', 'Tips', 'joint_derivatives', 'sample_kinds', 'speed_bounds']

#: Share of each rod limit the planner plans to: the bounds are sampled along each
#: primitive, the margin covers what lies between the samples.
ROD_MARGIN = 0.98
#: Sample spacing along a primitive for its rod bounds and the workspace check [m, rad].
SAMPLE_STEP_M = 0.002
SAMPLE_STEP_RAD = 0.05
#: Step of the finite differences that give the rods' derivatives along the path [m].
FD_STEP_M = 1.0e-4
#: Shares of the acceleration bound tried for the tangential part (the rest is left to
#: the speed-squared terms of curvature and of the IK).
_TANGENTIAL_SHARES = (1.0, 0.7, 0.5, 0.3, 0.15)

IntArray = np.ndarray[Any, np.dtype[np.int64]]
#: Primitive -> (tip, tilts or None, violation code) of its first sample outside.
Tips = dict[int, tuple[FloatArray, FloatArray | None, int]]


class SampleKinds(NamedTuple):
    """How each primitive is sampled: lines and long arcs along their length (direction
    derivatives), short planar arcs (the blends) at their middle (bounds over every
    direction of their plane); with each primitive's largest |p'| and curvature."""

    line_ix: list[int]
    arc_ix: list[int]
    arc_n: list[int]
    """Sample intervals of each arc of ``arc_ix``."""
    small_ix: list[int]
    speed: FloatArray
    curv: FloatArray


def sample_kinds(prims: list[Primitive]) -> SampleKinds:
    """The primitives sorted by how they are sampled (:class:`SampleKinds`)."""
    count = len(prims)
    line_ix: list[int] = []
    arc_ix: list[int] = []
    arc_n: list[int] = []
    small_ix: list[int] = []
    speed = np.ones(count)
    curv = np.zeros(count)
    step, step_rad = SAMPLE_STEP_M, SAMPLE_STEP_RAD
    for k, prim in enumerate(prims):
        if isinstance(prim, Line):
            line_ix.append(k)
            if type(prim) is Still:
                speed[k] = 0.0
            continue
        assert isinstance(prim, Arc)
        speed[k] = prim.speed_max
        curv[k] = prim.curvature_max
        if prim.length <= step and prim.planar:
            small_ix.append(k)
        else:
            arc_ix.append(k)
            arc_n.append(max(math.ceil(prim.length / step), math.ceil(prim.angle / step_rad),
                             4))
    return SampleKinds(line_ix, arc_ix, arc_n, small_ix, speed, curv)


def joint_derivatives(model: JointModel, prims: list[Primitive], kinds: SampleKinds,
                      length_arr: FloatArray, tilt0: FloatArray, dtilt: FloatArray
                      ) -> tuple[FloatArray, FloatArray, IntArray, Tips]:
    """Per primitive the largest |dq/ds| and |d2q/ds2| of the joints (g1, g2), the index
    of its first sample outside the workspace (-1: none) and that sample (``Tips``).
    The tilts are tilt0 + s dtilt along each primitive (used in tcp)."""
    count = len(prims)
    step, step_rad = SAMPLE_STEP_M, SAMPLE_STEP_RAD
    line_ix, arc_ix, arc_n, small_ix = kinds.line_ix, kinds.arc_ix, kinds.arc_n, kinds.small_ix
    tilts = (tilt0, dtilt) if model.tcp else None
    joints = len(model.names)
    g1 = np.zeros((count, joints))
    g2 = np.zeros((count, joints))
    first_bad = np.full(count, -1, dtype=np.int64)  # a sample outside, per primitive
    tips: Tips = {}
    if line_ix:
        lines = [prims[k] for k in line_ix]
        which = np.array(line_ix)
        line_len = length_arr[which]
        step_of = np.array([step_rad if type(p) is Still else step for p in lines])
        idx, s = _sample_params(line_len, np.maximum(np.ceil(line_len / step_of), 1.0)
                                .astype(np.int64))
        p, d1, d2 = eval_lines(np.array([p.start_m for p in lines]),  # type: ignore[attr-defined]
                               np.array([p.direction for p in lines]), idx, s)  # type: ignore[attr-defined]
        _sampled_bounds(model, which, idx, s, p, d1, d2, tilts, g1, g2, first_bad, tips)
    if arc_ix:
        arcs = [prims[k] for k in arc_ix]
        which = np.array(arc_ix)
        idx, s = _sample_params(length_arr[which], np.array(arc_n))
        p, d1, d2 = eval_arcs(arcs, idx, s)  # type: ignore[arg-type]
        _sampled_bounds(model, which, idx, s, p, d1, d2, tilts, g1, g2, first_bad, tips)
    if small_ix:
        _planar_bounds(model, [prims[k] for k in small_ix], np.array(small_ix),  # type: ignore[misc]
                       tilt0, g1, g2, first_bad, tips)
    return g1, g2, first_bad, tips


def _sampled_bounds(model: JointModel, which: IntArray, idx: IntArray, s: FloatArray,
                    p: FloatArray, d1: FloatArray, d2: FloatArray,
                    tilts: tuple[FloatArray, FloatArray] | None, g1: FloatArray,
                    g2: FloatArray, first_bad: IntArray,
                    tips: Tips) -> None:
    """|dq/ds|, |d2q/ds2| of the joints at samples p (derivatives d1, d2 along the path,
    parameters s) maximised per primitive into g1, g2 (rows ``which``); the workspace at
    each sample. ``tilts``: per primitive (tilt0, dtilt) in tcp, None in head_only.

    Finite differences along the second-order Taylor curve p + e p' + e^2/2 p'' (the
    first and second derivatives of q along it are q' and q''); the tilts are linear in
    s.
    """
    h = FD_STEP_M
    n = len(p)
    pts = np.concatenate((p, p + h * d1 + 0.5 * h * h * d2, p - h * d1 + 0.5 * h * h * d2))
    tl: FloatArray | None = None
    if tilts is not None:
        rows = which[idx]
        t0, dt = tilts[0][rows], tilts[1][rows]
        tl = t0 + s[:, None] * dt
        tl = np.concatenate((tl, tl + h * dt, tl - h * dt))
    q, poses, gantry = model.joints(pts, tl)
    q0, qp, qm = q[:n], q[n:2 * n], q[2 * n:]
    dq = np.abs(qp - qm) / (2.0 * h)
    ddq = np.abs(qp - 2.0 * q0 + qm) / (h * h)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    g1[which] = np.maximum.reduceat(dq, starts, axis=0)
    g2[which] = np.maximum.reduceat(ddq, starts, axis=0)
    _check_workspace(model, which, idx, p, None if tl is None else tl[:n], poses[:n],
                     gantry[:n], first_bad, tips)


def _planar_bounds(model: JointModel, arcs: list[Arc], which: IntArray, tilt0: FloatArray,
                   g1: FloatArray, g2: FloatArray, first_bad: IntArray,
                   tips: Tips) -> None:
    """Bounds of short planar arcs from the joints' first and second derivatives in the
    arc's plane at its middle: |q'| <= |grad q in the plane|, |q''| <= the largest
    |eigenvalue| of the plane's Hessian + curvature |grad q in the plane|. The arcs are
    blends, of constant tilts (``tilt0``, per primitive, used in tcp)."""
    h = FD_STEP_M
    n = len(arcs)
    ea = np.array([a.e1 for a in arcs])
    eb = np.array([a.e2 for a in arcs])
    mid = eval_arcs(arcs, np.arange(n), 0.5 * np.array([a.length for a in arcs]))[0]
    r2 = 1.0 / math.sqrt(2.0)
    offsets = [np.zeros_like(ea), h * ea, -h * ea, h * eb, -h * eb,
               h * r2 * (ea + eb), -h * r2 * (ea + eb), h * r2 * (ea - eb),
               -h * r2 * (ea - eb)]
    pts = np.concatenate([mid + o for o in offsets])
    tl = np.tile(tilt0[which], (9, 1)) if model.tcp else None
    q, poses, gantry = model.joints(pts, tl)
    q = q.reshape(9, n, q.shape[1])
    q0 = q[0]
    ja = (q[1] - q[2]) / (2.0 * h)
    jb = (q[3] - q[4]) / (2.0 * h)
    haa = (q[1] - 2.0 * q0 + q[2]) / (h * h)
    hbb = (q[3] - 2.0 * q0 + q[4]) / (h * h)
    # second derivative along (ea + eb)/sqrt2 and (ea - eb)/sqrt2: (haa + hbb)/2 +- hab
    hab = ((q[5] - 2.0 * q0 + q[6]) - (q[7] - 2.0 * q0 + q[8])) / (2.0 * h * h)
    grad = np.hypot(ja, jb)
    spectral = np.abs(0.5 * (haa + hbb)) + np.hypot(0.5 * (haa - hbb), hab)
    curv = np.array([a.curvature_max for a in arcs])[:, None]
    g1[which] = grad
    g2[which] = spectral + curv * grad
    _check_workspace(model, which, np.arange(n), mid, None if tl is None else tl[:n],
                     poses[:n], gantry[:n], first_bad, tips)


def _check_workspace(model: JointModel, which: IntArray, idx: IntArray, p: FloatArray,
                     tl: FloatArray | None, poses: FloatArray, gantry: FloatArray,
                     first_bad: IntArray,
                     tips: Tips) -> None:
    code = model.violations(poses, gantry)
    if not np.any(code):
        return
    for i in np.flatnonzero(code):
        k = int(which[idx[i]])
        if first_bad[k] < 0:
            first_bad[k] = i
            tips[k] = (p[i], None if tl is None else tl[i], int(code[i]))


def _sample_params(lengths: FloatArray, intervals: IntArray) -> tuple[IntArray, FloatArray]:
    """(primitive index, parameter) of every sample: intervals + 1 per primitive, evenly
    spaced over its length, ends included."""
    counts = intervals + 1
    idx = np.repeat(np.arange(len(lengths)), counts)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    local = np.arange(int(counts.sum())) - first[idx]
    return idx, lengths[idx] * local / intervals[idx]


def speed_bounds(m: MachineParams, model: JointModel, speed: FloatArray, curv: FloatArray,
                  g1: FloatArray, g2: FloatArray, feed: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """Each primitive's speed cap and tangential acceleration bound [m/s, m/s^2].

    Speed: |p'| v <= path speed, |q'| v <= rod rate. Acceleration of the path parameter
    a: |p'| |a| + |p''| v^2 <= path acceleration and |q'| |a| + |q''| v^2 <= rod
    acceleration, the tangential share of the bound taken from _TANGENTIAL_SHARES (the
    largest that leaves the speed at its cap or the feed).
    """
    v_rod = model.velocity_max * ROD_MARGIN  # per joint
    a_rod = model.acceleration_max * ROD_MARGIN
    with np.errstate(divide='ignore', invalid='ignore'):
        v_caps = np.minimum(m.path_velocity_max_m_s / speed, np.min(v_rod / g1, axis=1))
        a_full = np.minimum(m.path_acceleration_max_m_s2 / speed, np.min(a_rod / g1, axis=1))
        best_v = np.full(len(speed), -1.0)
        best_a = np.zeros(len(speed))
        done = np.zeros(len(speed), dtype=bool)
        want = np.minimum(v_caps, feed)
        for share in _TANGENTIAL_SHARES:
            acc = share * a_full
            room = np.where(curv > 0, (m.path_acceleration_max_m_s2 - speed * acc) / curv,
                            np.inf)
            rod_room = np.where(g2 > 0, (a_rod - g1 * acc[:, None]) / g2, np.inf)
            room = np.minimum(room, np.min(rod_room, axis=1))
            v_acc = np.sqrt(np.maximum(room, 0.0))
            v = np.minimum(v_caps, v_acc)
            better = ~done & ((best_v < 0) | (v > best_v * 1.0001))
            best_v = np.where(better, v, best_v)
            best_a = np.where(better, acc, best_a)
            done |= v_acc >= want
    return best_v, best_a

"""Vectorised exact rod motion of tip motions: rod lengths, rates and accelerations."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.kinematics import Kinematics
from ..core.params import MachineParams
from ..core.validate import FloatArray

__all__ = ['rod_motion_of_tips']


def rod_motion_of_tips(machine: MachineParams, tips: Any, velocities: Any,
                       accelerations: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rod lengths [m], rates [m/s] and accelerations [m/s^2], (N, 3) each, of tip motions.

    :meth:`Kinematics.rod_motion_from_tip` on arrays, by the same closed forms differentiated
    in time: the axis n = -tip / |tip| and zp = |tip| - Ld, the platform's frame e2 =
    (0, n_z, -n_y) / |.|, e1 = e2 x n, the joint points e1 px + e2 py - zp n, and
    L'' = u . d'' + (|d'|^2 - L'^2) / L for each rod vector d. No workspace check.
    """
    t = np.asarray(tips, dtype=float).reshape(-1, 3)
    v = np.asarray(velocities, dtype=float).reshape(-1, 3)
    a = np.asarray(accelerations, dtype=float).reshape(-1, 3)

    def dot(p: FloatArray, q: FloatArray) -> FloatArray:
        return np.einsum('ij,ij->i', p, q)  # type: ignore[no-any-return]

    def unit(p: FloatArray, p1: FloatArray, p2: FloatArray
             ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """p / |p| and its first two time derivatives, with |p| and |p|'."""
        m = np.linalg.norm(p, axis=1)
        u = p / m[:, None]
        m1 = dot(u, p1)
        u1 = (p1 - u * m1[:, None]) / m[:, None]
        m2 = dot(u, p2) + m * dot(u1, u1)
        u2 = (p2 - u * m2[:, None] - 2.0 * u1 * m1[:, None]) / m[:, None]
        return u, u1, u2, m, m1

    s, s1, s2, r, r1 = unit(t, v, a)
    n, n1, n2 = -s, -s1, -s2
    z = r - machine.tool_length_m
    z1 = r1
    z2 = dot(s, a) + r * dot(s1, s1)

    def perp(p: FloatArray) -> FloatArray:
        return np.column_stack((np.zeros(len(p)), p[:, 2], -p[:, 1]))

    e2, e21, e22, _, _ = unit(perp(n), perp(n1), perp(n2))
    e1 = np.cross(e2, n)
    e11 = np.cross(e21, n) + np.cross(e2, n1)
    e12 = np.cross(e22, n) + 2.0 * np.cross(e21, n1) + np.cross(e2, n2)
    kin = Kinematics(machine)
    out = np.empty((3, len(t), 3))
    for i, (bx, by, px, py) in enumerate(kin.kernel.joints):
        d = px * e1 + py * e2 - z[:, None] * n - np.array([bx, by, 0.0])
        d1 = px * e11 + py * e21 - z1[:, None] * n - z[:, None] * n1
        d2 = (px * e12 + py * e22 - z2[:, None] * n - 2.0 * z1[:, None] * n1
              - z[:, None] * n2)
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        rate = dot(u, d1)
        out[0, :, i] = length
        out[1, :, i] = rate
        out[2, :, i] = dot(u, d2) + (dot(d1, d1) - rate * rate) / length
    return out[0], out[1], out[2]

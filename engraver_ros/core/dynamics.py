"""Lagrangian dynamics of the working head in pose coordinates and in rod space."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .kernel import HeadKernel, Vec, solve3
from .kinematics import Kinematics, WorkspaceError
from .params import MachineParams
from .validate import FloatArray, vec3

__all__ = ['Dynamics', 'RodSpaceTerms']


def _sym(m: tuple[float, ...]) -> FloatArray:
    m11, m12, m13, m22, m23, m33 = m
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def _polarize(quad: Callable[[FloatArray], FloatArray], rate: FloatArray) -> FloatArray:
    """Matrix V with V @ e_j = B(rate, e_j), B the symmetric bilinear form of ``quad``.

    ``quad`` is exactly quadratic in its argument, so polarization is exact (no
    finite-difference error): for the Coriolis vector it yields the Christoffel matrix.
    """
    cols = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1.0
        cols.append((quad(rate + e) - quad(rate - e)) / 4.0)
    return np.array(cols).T


@dataclass(frozen=True)
class RodSpaceTerms:
    """Dynamics terms in rod space: M(q) q'' + c + G = tau, q the rod lengths, tau rod forces."""

    pose: FloatArray
    """Pose (alpha, beta, zp) of the rod lengths [rad, rad, m]."""
    pose_rate: FloatArray
    """Pose rate [rad/s, rad/s, m/s]."""
    jacobian: FloatArray
    """Rod Jacobian J_L: rod rates = J_L @ pose rate."""
    mass: FloatArray
    """Rod-space inertia M(q) [kg]."""
    coriolis: FloatArray
    """Coriolis and centrifugal forces c = V(q, q') q' [N]."""
    gravity: FloatArray
    """Gravity forces G(q) [N]."""


class Dynamics:
    """Inertia, Coriolis and gravity terms of one machine description.

    Pose space: M(x) x'' + V(x, x') x' + G(x) = J_L^T F + J_T^T f, with x the pose, F the
    rod forces [N] and f an external force on the tool tip [N]. Rod space: the same
    equations with the rod lengths as coordinates and tau = F.
    """

    def __init__(self, params: MachineParams) -> None:
        self.params = params
        self.kinematics = Kinematics(params)
        self.kernel: HeadKernel = self.kinematics.kernel

    # -- pose space -------------------------------------------------------------------------

    def _terms(self, pose: Any, pose_rate: Any) -> tuple[Any, ...]:
        x = vec3(pose, 'pose')
        v = vec3(pose_rate, 'pose_rate')
        return self.kernel.terms(*x.tolist(), *v.tolist())

    def mass_matrix(self, pose: Any) -> FloatArray:
        """Inertia matrix M(x) in pose coordinates [kg m^2, kg m, kg]."""
        return _sym(self._terms(pose, np.zeros(3))[0])

    def coriolis_vector(self, pose: Any, pose_rate: Any) -> FloatArray:
        """c = V(x, x') x' [N m, N m, N]."""
        return np.array(self._terms(pose, pose_rate)[1])

    def coriolis_matrix(self, pose: Any, pose_rate: Any) -> FloatArray:
        """Christoffel-consistent V(x, x'): x'^T (M' - 2 V) x' = 0 and V(x, 0) = 0."""
        x = vec3(pose, 'pose')
        v = vec3(pose_rate, 'pose_rate')
        return _polarize(lambda r: np.array(self.kernel.terms(*x.tolist(), *r.tolist())[1]), v)

    def gravity(self, pose: Any) -> FloatArray:
        """G(x) = dU/dx [N m, N m, N]."""
        return np.array(self._terms(pose, np.zeros(3))[2])

    def kinetic_energy(self, pose: Any, pose_rate: Any) -> float:
        """Kinetic energy 0.5 x'^T M x' [J]."""
        v = vec3(pose_rate, 'pose_rate')
        return float(0.5 * v @ self.mass_matrix(pose) @ v)

    def potential_energy(self, pose: Any) -> float:
        """Gravitational potential energy, zero at the static platform's height [J]."""
        return self.kernel.potential_energy(*vec3(pose, 'pose').tolist())

    def total_energy(self, pose: Any, pose_rate: Any) -> float:
        """Kinetic plus potential energy [J] (end stops not included)."""
        return self.kinetic_energy(pose, pose_rate) + self.potential_energy(pose)

    def generalized_tip_force(self, pose: Any, tip_force: Any) -> FloatArray:
        """Generalized force J_T^T f of a force f [N] at the tool tip (base_link)."""
        f = vec3(tip_force, 'tip_force')
        return self.kinematics.tip_jacobian(pose).T @ f

    def forward(self, pose: Any, pose_rate: Any, rod_forces: Any,
                tip_force: Any = None) -> FloatArray:
        """Pose accelerations for rod forces [N] and a tip force [N] (no end stops)."""
        x = vec3(pose, 'pose')
        v = vec3(pose_rate, 'pose_rate')
        forces = vec3(rod_forces, 'rod_forces')
        f = np.zeros(3) if tip_force is None else vec3(tip_force, 'tip_force')
        return np.array(self.kernel.accel(tuple(x), tuple(v), tuple(forces), tuple(f),
                                          stops=False))

    def inverse(self, pose: Any, pose_rate: Any, pose_acceleration: Any,
                tip_force: Any = None) -> FloatArray:
        """Rod forces [N] that produce ``pose_acceleration`` under a tip force [N]."""
        x = vec3(pose, 'pose')
        acc = vec3(pose_acceleration, 'pose_acceleration')
        mm, c, g, _, rows, _, _ = self._terms(x, pose_rate)
        q = _sym(mm) @ acc + np.array(c) + np.array(g)
        if tip_force is not None:
            q = q - self.generalized_tip_force(x, tip_force)
        return np.linalg.solve(np.array(rows).T, q)

    # -- rod space --------------------------------------------------------------------------

    def rod_space(self, lengths: Any, rates: Any, check: bool = False) -> RodSpaceTerms:
        """Rod-space terms at rod lengths [m] and rates [m/s] (forward kinematics inside).

        Args:
            check: raise WorkspaceError for lengths outside the stroke.
        """
        pose = self.kinematics.pose_from_rod_lengths(lengths, check=check)
        qd = vec3(rates, 'rates')
        kernel = self.kernel
        _, rows, _ = kernel.rod_lengths(*pose.tolist())
        jac = np.array(rows)
        jinv = np.linalg.inv(jac)
        pose_rate = jinv @ qd
        mm, c, g, _, _, _, bias = kernel.terms(*pose.tolist(), *pose_rate.tolist())
        m_pose = _sym(mm)
        m_rod = jinv.T @ m_pose @ jinv
        coriolis = jinv.T @ (np.array(c) - m_pose @ (jinv @ np.array(bias)))
        return RodSpaceTerms(pose=pose, pose_rate=pose_rate, jacobian=jac,
                             mass=0.5 * (m_rod + m_rod.T), coriolis=coriolis,
                             gravity=jinv.T @ np.array(g))

    def rod_inverse_values(self, lengths: Vec, rates: Vec, accelerations: Vec) -> Vec:
        """:meth:`rod_inverse` without a tip force, on plain floats: the laws' hot path.

        tau = J^-T (M J^-1 (q'' - J' x') + c + G) at the pose of the rod lengths
        [m], rates [m/s] and accelerations [m/s^2]; the caller has checked the inputs are
        finite.

        Raises:
            WorkspaceError: the forward kinematics fails or the rod Jacobian is singular.
        """
        (a, b, z), rows = self.kinematics.forward_values(lengths)
        xd = solve3(rows, rates[0], rates[1], rates[2])
        if xd is None:
            raise WorkspaceError(f'rod Jacobian singular at pose {[a, b, z]}')
        mm, c, g, _, _, _, bias = self.kernel.terms(a, b, z, xd[0], xd[1], xd[2])
        xdd = solve3(rows, accelerations[0] - bias[0], accelerations[1] - bias[1],
                     accelerations[2] - bias[2])
        assert xdd is not None  # same matrix as for the rates
        m11, m12, m13, m22, m23, m33 = mm
        x1, x2, x3 = xdd
        w1 = m11 * x1 + m12 * x2 + m13 * x3 + c[0] + g[0]
        w2 = m12 * x1 + m22 * x2 + m23 * x3 + c[1] + g[1]
        w3 = m13 * x1 + m23 * x2 + m33 * x3 + c[2] + g[2]
        (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = rows
        tau = solve3([(r11, r21, r31), (r12, r22, r32), (r13, r23, r33)], w1, w2, w3)
        assert tau is not None  # the transpose of a regular matrix
        return tau

    def rod_coriolis_matrix(self, lengths: Any, rates: Any) -> FloatArray:
        """Christoffel-consistent V(q, q') in rod space [kg/s]."""
        qd = vec3(rates, 'rates')
        return _polarize(lambda r: self.rod_space(lengths, r).coriolis, qd)

    def rod_forward(self, lengths: Any, rates: Any, rod_forces: Any,
                    tip_force: Any = None) -> FloatArray:
        """Rod accelerations [m/s^2] under rod forces [N] and a tip force [N]."""
        terms = self.rod_space(lengths, rates)
        tau = vec3(rod_forces, 'rod_forces').copy()
        if tip_force is not None:
            tau += np.linalg.solve(terms.jacobian.T,
                                   self.generalized_tip_force(terms.pose, tip_force))
        return np.linalg.solve(terms.mass, tau - terms.coriolis - terms.gravity)

    def rod_inverse(self, lengths: Any, rates: Any, accelerations: Any,
                    tip_force: Any = None) -> FloatArray:
        """Rod forces [N] that produce rod ``accelerations`` [m/s^2] under a tip force [N]."""
        terms = self.rod_space(lengths, rates)
        tau = terms.mass @ vec3(accelerations, 'accelerations') + terms.coriolis + terms.gravity
        if tip_force is not None:
            tau -= np.linalg.solve(terms.jacobian.T,
                                   self.generalized_tip_force(terms.pose, tip_force))
        return tau

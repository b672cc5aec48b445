"""Coupled Lagrangian dynamics of the 5-DOF machine: the gantry (x_g, y_g) and the head.

base_link = world translated by (x_g, y_g, 0) (docs/conventions.md, "The 5-DOF machine"), so every
moving body of the head has the world velocity (x_g', y_g', 0) + its base_link velocity.
With p(x) = sum_i m_i r_i the first moment of the head's moving bodies in base_link (x the
head's pose (alpha, beta, zp)) and m_h their mass, the kinetic energy is

    T = T_head(x, x') + 1/2 m_X x_g'^2 + 1/2 m_Y y_g'^2 + (x_g', y_g') . d/dt p_xy(x),

m_X = X carriage + m_h + J_X (2 pi / lead)^2, m_Y = bridge + X carriage + m_h + J_Y / r^2
(rotational energy does not change under translation). In the coordinates
s = (x_g, y_g, alpha, beta, zp), with P = dp_xy/dx (2x3):

    M = [[diag(m_X, m_Y), P], [P^T, M_head]],
    c = (d^2 p_xy/dt^2 at x'' = 0, c_head)       (the coupling adds no pose Coriolis term:
                                                   d/dt dT_c/dx' - dT_c/dx = P^T g''),
    G = (0, 0, G_head)                           (the gantry moves horizontally).

Joint space q = (x_g, y_g, L1, L2, L3) maps as the head's rod space does
(:meth:`Dynamics.rod_space`): x' = J_L^-1 L', x'' = J_L^-1 (L'' - J_L' x'), so with
S = diag(I2, J_L^-1): M_q = S^T M S, c_q = S^T (c - M (0, J_L^-1 J_L' x')), G_q = S^T G;
generalized forces: the axis forces [N] and the rod forces [N]. The gantry axes add
friction F = c_v v + F_c tanh(v / v_s); the rods have none (as in the head's model). End
stops (rods) and travel limits (gantry) are not part of these terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, isfinite, pi, sin, tanh
from typing import Any

import numpy as np

from .dynamics import Dynamics
from .integrator import PlantDivergedError, check_proposed
from .kernel import HeadKernel, Vec, solve3, solve_spd3
from .kinematics import WorkspaceError
from .params import MachineParams
from .validate import FloatArray, finite_array

__all__ = ['GantryDynamics', 'GantryPlant', 'GantryStep', 'HeadMoment', 'rk4_step']

#: p_xy [kg m], its Jacobian rows dp_x/dx, dp_y/dx, and the bias d^2 p_xy/dt^2 at x'' = 0.
HeadMoment = tuple[tuple[float, float], tuple[Vec, Vec], tuple[float, float]]

State5 = tuple[float, float, float, float, float]


def _vec5(value: Any, name: str) -> FloatArray:
    return finite_array(value, name, (5,))


class GantryDynamics:
    """Inertia, Coriolis, gravity and friction terms of the 5-DOF machine.

    Joint space (the public numpy methods): q = (x_g, y_g, L1, L2, L3) [m], rates [m/s],
    generalized forces tau = (F_x, F_y, F_1, F_2, F_3) [N]: M(q) q'' + c(q, q') + G(q)
    + friction(q') = tau. Pose space (the ``*_values`` methods on plain floats, the hot
    path): s = (x_g, y_g, alpha, beta, zp) with generalized forces
    (F_x, F_y, J_L^T (F_1, F_2, F_3)).
    """

    def __init__(self, params: MachineParams) -> None:
        self.params = params
        self.head = Dynamics(params)
        self.kernel: HeadKernel = self.head.kernel
        p = params
        self.head_mass_kg = (p.platform_mass_kg + p.chain_mass_kg + p.payload_mass_kg
                             + 3.0 * p.rod_mass_kg)
        """Mass of the head's moving bodies (platform, chain, payload, rods) [kg]."""
        self.x_reflected_mass_kg = (p.gantry_x_motor_inertia_kg_m2
                                    * (2.0 * pi / p.gantry_x_lead_m) ** 2)
        """X motor inertia reflected through the ball screw [kg]."""
        self.y_reflected_mass_kg = p.gantry_y_motor_inertia_kg_m2 / p.gantry_y_pinion_radius_m ** 2
        """Y motor inertia reflected through the pinion [kg]."""
        carried = p.gantry_x_mass_kg + p.static_platform_mass_kg + self.head_mass_kg
        self.x_mass_kg = carried + self.x_reflected_mass_kg
        """m_X: everything X moves (the carriage, the static platform, the head's moving
        bodies), reflected inertia included [kg]."""
        self.y_mass_kg = p.gantry_y_mass_kg + carried + self.y_reflected_mass_kg
        """m_Y: everything Y moves, reflected inertia included [kg]."""
        self._rod_mass_kg = p.rod_mass_kg
        self._joint_base_moment = (p.rod_mass_kg * sum(b[0] for b in self.kernel.base),
                                   p.rod_mass_kg * sum(b[1] for b in self.kernel.base))
        self._friction = ((p.gantry_x_viscous_n_s_m, p.gantry_x_coulomb_n),
                          (p.gantry_y_viscous_n_s_m, p.gantry_y_coulomb_n))
        self._vs = p.gantry_coulomb_velocity_m_s

    # -- the head's first moment ------------------------------------------------------------

    def head_moment_values(self, a: float, b: float, z: float, da: float, db: float,
                           dz: float) -> HeadMoment:
        """First moment p_xy = sum m_i r_i,xy of the head's moving bodies in base_link.

        Returns:
            (p_xy [kg m], rows of P = dp_xy/dx, bias d^2 p_xy/dt^2 at x'' = 0 [kg m/s^2]).
            Bodies: the axis bodies at -(a_k + k zp) n (sum of moments -D(zp) n, the
            kernel's D = d0 + d1 zp); per rod, cylinder and piston (moment
            m_rod B_i + S_i u_i, S_i = m1 c1 + m2 (L_i - c2), from the kernel's rod loop).
        """
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        rods: list[float] = []
        self.kernel.trig_terms(sa, ca, sb, cb, z, da, db, dz, rods)
        return self._moment(sa, ca, sb, cb, z, da, db, dz, rods)

    def _moment(self, sa: float, ca: float, sb: float, cb: float, z: float, da: float,
                db: float, dz: float, rods: list[float]) -> HeadMoment:
        """:meth:`head_moment_values` from the rods' share the kernel computed."""
        k = self.kernel
        big_d = k.d0 + k.d1 * z
        d1 = k.d1
        # Axis bodies: -D n, n = (sb, -sa cb, ca cb), and d/d(alpha, beta, zp) (x, y rows).
        n1x, n1y = cb * db, -ca * cb * da + sa * sb * db
        n2x = -sb * db * db
        n2y = sa * cb * da * da + 2.0 * ca * sb * da * db + sa * cb * db * db
        mx, my, jx0, jx1, jx2, jy0, jy1, jy2, hx, hy = rods
        base_x, base_y = self._joint_base_moment
        return ((-big_d * sb + base_x + mx, big_d * sa * cb + base_y + my),
                ((jx0, -big_d * cb + jx1, -d1 * sb + jx2),
                 (big_d * ca * cb + jy0, -big_d * sa * sb + jy1, d1 * sa * cb + jy2)),
                (-big_d * n2x - 2.0 * d1 * dz * n1x + hx,
                 -big_d * n2y - 2.0 * d1 * dz * n1y + hy))

    # -- pose space, plain floats -----------------------------------------------------------

    def friction_values(self, xd_m_s: float, yd_m_s: float) -> tuple[float, float]:
        """Gantry friction forces c v + F_c tanh(v / v_s) on X and Y [N] (oppose motion)."""
        (cx, fx), (cy, fy) = self._friction
        vs = self._vs
        return (cx * xd_m_s + fx * tanh(xd_m_s / vs), cy * yd_m_s + fy * tanh(yd_m_s / vs))

    def accel_values(self, s: State5, sd: State5, axis_forces: tuple[float, float],
                     rod_forces: Vec, friction: bool = True,
                     tip_force: Vec = (0.0, 0.0, 0.0), stops: bool = False) -> State5:
        """Forward dynamics in pose space: s'' for axis forces [N] and rod forces [N].

        The 5x5 system is solved by its Schur complement on the (diagonal) gantry block.

        Args:
            s, sd: pose-space state (x_g, y_g, alpha, beta, zp) and its rate.
            axis_forces: gantry X and Y drive forces [N].
            rod_forces: rod forces, positive extending the rod [N].
            friction: apply the gantry friction.
            tip_force: external force on the tool tip (world = base_link axes) [N]; its
                generalized force is (f_x, f_y, J_T^T f), the tip moving with the gantry.
            stops: add the rods' end-stop forces beyond the stroke (as the head's Plant).

        Raises:
            ValueError: the head's Schur complement is not positive definite.
        """
        a, b, z = s[2], s[3], s[4]
        gxd, gyd, da, db, dz = sd
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        rods: list[float] = []
        terms = self.kernel.trig_terms(sa, ca, sb, cb, z, da, db, dz, rods)
        mm = terms[0]
        _, (px, py), (hx, hy) = self._moment(sa, ca, sb, cb, z, da, db, dz, rods)
        qx, qy = axis_forces[0] - hx + tip_force[0], axis_forces[1] - hy + tip_force[1]
        if friction:
            ffx, ffy = self.friction_values(gxd, gyd)
            qx, qy = qx - ffx, qy - ffy
        # the head's rows: its rod, end-stop and tip forces as in HeadKernel.accel
        q1, q2, q3 = self.kernel.pose_forces(sa, ca, sb, cb, z, terms, rod_forces, tip_force,
                                             stops)
        ix, iy = 1.0 / self.x_mass_kg, 1.0 / self.y_mass_kg
        m11, m12, m13, m22, m23, m33 = mm
        schur = (m11 - ix * px[0] * px[0] - iy * py[0] * py[0],
                 m12 - ix * px[0] * px[1] - iy * py[0] * py[1],
                 m13 - ix * px[0] * px[2] - iy * py[0] * py[2],
                 m22 - ix * px[1] * px[1] - iy * py[1] * py[1],
                 m23 - ix * px[1] * px[2] - iy * py[1] * py[2],
                 m33 - ix * px[2] * px[2] - iy * py[2] * py[2])
        wx, wy = ix * qx, iy * qy
        x1, x2, x3 = solve_spd3(schur, q1 - px[0] * wx - py[0] * wy,
                                q2 - px[1] * wx - py[1] * wy, q3 - px[2] * wx - py[2] * wy)
        gxdd = wx - ix * (px[0] * x1 + px[1] * x2 + px[2] * x3)
        gydd = wy - iy * (py[0] * x1 + py[1] * x2 + py[2] * x3)
        return (gxdd, gydd, x1, x2, x3)

    # -- pose space, numpy ------------------------------------------------------------------

    def pose_terms(self, s: Any, sd: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
        """M, c = V(s, s') s' and G in pose space s = (x_g, y_g, alpha, beta, zp)."""
        sv, sdv = _vec5(s, 's'), _vec5(sd, 'sd')
        a, b, z = sv[2:].tolist()
        da, db, dz = sdv[2:].tolist()
        return self._pose_terms(a, b, z, da, db, dz)[:3]

    def _pose_terms(self, a: float, b: float, z: float, da: float, db: float, dz: float
                    ) -> tuple[FloatArray, FloatArray, FloatArray, list[float]]:
        """:meth:`pose_terms` and the rods' bias accelerations J_L' x' [m/s^2], from one
        pass of the kernel's rod loop."""
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        rods: list[float] = []
        mm, c, g, _, _, _, bias = self.kernel.trig_terms(sa, ca, sb, cb, z, da, db, dz, rods)
        _, prow, h = self._moment(sa, ca, sb, cb, z, da, db, dz, rods)
        m = np.zeros((5, 5))
        m[0, 0], m[1, 1] = self.x_mass_kg, self.y_mass_kg
        m[0, 2:], m[1, 2:] = prow
        m[2:, 0], m[2:, 1] = prow
        m11, m12, m13, m22, m23, m33 = mm
        m[2:, 2:] = [[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]]
        return m, np.array([h[0], h[1], *c]), np.array([0.0, 0.0, *g]), bias

    # -- joint space ------------------------------------------------------------------------

    def _pose(self, q: FloatArray) -> tuple[Vec, list[Vec]]:
        lengths = (float(q[2]), float(q[3]), float(q[4]))
        try:
            return self.head.kinematics.forward_values(lengths)
        except ArithmeticError as exc:
            raise WorkspaceError(f'no pose for rod lengths {list(lengths)}: {exc}') from exc

    def joint_terms(self, q: Any, qd: Any
                    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Joint-space M(q) [kg], c(q, q') [N], G(q) [N], pose s and pose rate s'.

        Raises:
            WorkspaceError: no pose for the rod lengths, or a singular rod Jacobian.
        """
        qv, qdv = _vec5(q, 'q'), _vec5(qd, 'qd')
        (a, b, z), rows = self._pose(qv)
        xd = solve3(rows, float(qdv[2]), float(qdv[3]), float(qdv[4]))
        if xd is None:
            raise WorkspaceError(f'rod Jacobian singular at pose {[a, b, z]}')
        s = np.array([qv[0], qv[1], a, b, z])
        sd = np.array([qdv[0], qdv[1], *xd])
        m, c, g, bias = self._pose_terms(a, b, z, xd[0], xd[1], xd[2])
        jinv = np.linalg.inv(np.array(rows))
        smap = np.eye(5)
        smap[2:, 2:] = jinv
        extra = np.zeros(5)
        extra[2:] = jinv @ np.array(bias)
        m_q = smap.T @ m @ smap
        c_q = smap.T @ (c - m @ extra)
        return 0.5 * (m_q + m_q.T), c_q, smap.T @ g, s, sd

    def mass_matrix(self, q: Any) -> FloatArray:
        """Joint-space inertia M(q), 5x5 [kg]."""
        return self.joint_terms(q, np.zeros(5))[0]

    def coriolis_vector(self, q: Any, qd: Any) -> FloatArray:
        """c = C(q, q') q' [N] in joint space."""
        return self.joint_terms(q, qd)[1]

    def coriolis_matrix(self, q: Any, qd: Any) -> FloatArray:
        """Christoffel C(q, q') [kg/s]: C q' = c, M' - 2 C skew-symmetric.

        c is exactly quadratic in q', so polarization gives the Christoffel matrix exactly.
        """
        qdv = _vec5(qd, 'qd')
        cols = []
        for j in range(5):
            e = np.zeros(5)
            e[j] = 1.0
            cols.append((self.coriolis_vector(q, qdv + e) - self.coriolis_vector(q, qdv - e))
                        / 4.0)
        return np.array(cols).T

    def gravity(self, q: Any) -> FloatArray:
        """G(q) = dU/dq [N]; zero on the gantry axes."""
        return self.joint_terms(q, np.zeros(5))[2]

    def friction(self, qd: Any) -> FloatArray:
        """Friction forces [N]: c v + F_c tanh(v / v_s) on the gantry axes, none on the rods."""
        qdv = _vec5(qd, 'qd')
        fx, fy = self.friction_values(float(qdv[0]), float(qdv[1]))
        return np.array([fx, fy, 0.0, 0.0, 0.0])

    def generalized_tip_force(self, q: Any, tip_force: Any) -> FloatArray:
        """Joint-space generalized force of a force f [N] on the tool tip (world axes).

        The tip is at (x_g, y_g, 0) + tip(x): (f_x, f_y, J_L^-T J_T^T f).
        """
        qv = _vec5(q, 'q')
        f = finite_array(tip_force, 'tip_force', (3,))
        pose, rows = self._pose(qv)
        pose_force = self.head.generalized_tip_force(np.array(pose), f)
        return np.array([f[0], f[1], *np.linalg.solve(np.array(rows).T, pose_force)])

    def forward_dynamics(self, q: Any, qd: Any, tau: Any, friction: bool = True,
                         tip_force: Any = None) -> FloatArray:
        """Joint accelerations q'' [m/s^2] for tau = (F_x, F_y, F_1, F_2, F_3) [N].

        Args:
            friction: apply the gantry friction.
            tip_force: external force on the tool tip, world axes [N] (None: none).
        """
        m, c, g, _, _ = self.joint_terms(q, qd)
        rhs = _vec5(tau, 'tau') - c - g
        if friction:
            rhs = rhs - self.friction(qd)
        if tip_force is not None:
            rhs = rhs + self.generalized_tip_force(q, tip_force)
        return np.linalg.solve(m, rhs)

    def inverse_dynamics(self, q: Any, qd: Any, qdd: Any, friction: bool = True,
                         tip_force: Any = None) -> FloatArray:
        """Generalized forces tau [N] that produce joint accelerations q'' [m/s^2]."""
        m, c, g, _, _ = self.joint_terms(q, qd)
        tau = m @ _vec5(qdd, 'qdd') + c + g
        if friction:
            tau = tau + self.friction(qd)
        if tip_force is not None:
            tau = tau - self.generalized_tip_force(q, tip_force)
        return tau

    def tip_position(self, q: Any) -> FloatArray:
        """Tool tip position in world [m]."""
        qv = _vec5(q, 'q')
        x, y, z = self.kernel.tip(*self._pose(qv)[0])
        return np.array([qv[0] + x, qv[1] + y, z])

    def kinetic_energy(self, q: Any, qd: Any) -> float:
        """Kinetic energy 1/2 q'^T M q' [J] (motor rotors included)."""
        qdv = _vec5(qd, 'qd')
        return float(0.5 * qdv @ self.mass_matrix(q) @ qdv)

    def potential_energy(self, q: Any) -> float:
        """Gravitational potential energy [J]: the head's (the gantry moves horizontally)."""
        a, b, z = self._pose(_vec5(q, 'q'))[0]
        return self.kernel.potential_energy(a, b, z)

    def total_energy(self, q: Any, qd: Any) -> float:
        """Kinetic plus potential energy [J]."""
        return self.kinetic_energy(q, qd) + self.potential_energy(q)

    def momentum_xy(self, q: Any, qd: Any) -> FloatArray:
        """Generalized momenta dT/dx_g', dT/dy_g' [kg m/s] (conserved without axis forces)."""
        qdv = _vec5(qd, 'qd')
        return (self.mass_matrix(q) @ qdv)[:2]

    def head_com_xy(self, q: Any) -> FloatArray:
        """Centre of mass of the head's moving bodies in world x, y [m]."""
        qv = _vec5(q, 'q')
        a, b, z = self._pose(qv)[0]
        (mx, my), _, _ = self.head_moment_values(a, b, z, 0.0, 0.0, 0.0)
        return np.array([qv[0] + mx / self.head_mass_kg, qv[1] + my / self.head_mass_kg])

    def energy_values(self, s: State5, sd: State5) -> float:
        """Total energy [J] at a pose-space state (plain floats in, float out)."""
        m, _, _ = self.pose_terms(s, (0.0,) * 5)
        v = np.array(sd)
        return float(0.5 * v @ m @ v) + self.kernel.potential_energy(s[2], s[3], s[4])


def rk4_step(dyn: GantryDynamics, s: State5, sd: State5, axis_forces: tuple[float, float],
             rod_forces: Vec, h: float, friction: bool = True,
             tip_force: Vec = (0.0, 0.0, 0.0), stops: bool = False
             ) -> tuple[State5, State5]:
    """One classic RK4 step of the pose-space model, inputs held (as the head's Plant)."""
    acc = dyn.accel_values
    hh = 0.5 * h
    x0, x1, x2, x3, x4 = s
    v0, v1, v2, v3, v4 = sd
    k1 = acc(s, sd, axis_forces, rod_forces, friction, tip_force, stops)
    sb = (x0 + hh * v0, x1 + hh * v1, x2 + hh * v2, x3 + hh * v3, x4 + hh * v4)
    vb = (v0 + hh * k1[0], v1 + hh * k1[1], v2 + hh * k1[2], v3 + hh * k1[3], v4 + hh * k1[4])
    k2 = acc(sb, vb, axis_forces, rod_forces, friction, tip_force, stops)
    sc = (x0 + hh * vb[0], x1 + hh * vb[1], x2 + hh * vb[2], x3 + hh * vb[3], x4 + hh * vb[4])
    vc = (v0 + hh * k2[0], v1 + hh * k2[1], v2 + hh * k2[2], v3 + hh * k2[3], v4 + hh * k2[4])
    k3 = acc(sc, vc, axis_forces, rod_forces, friction, tip_force, stops)
    se = (x0 + h * vc[0], x1 + h * vc[1], x2 + h * vc[2], x3 + h * vc[3], x4 + h * vc[4])
    ve = (v0 + h * k3[0], v1 + h * k3[1], v2 + h * k3[2], v3 + h * k3[3], v4 + h * k3[4])
    k4 = acc(se, ve, axis_forces, rod_forces, friction, tip_force, stops)
    k6 = h / 6.0
    xn = (x0 + k6 * (v0 + 2.0 * (vb[0] + vc[0]) + ve[0]),
          x1 + k6 * (v1 + 2.0 * (vb[1] + vc[1]) + ve[1]),
          x2 + k6 * (v2 + 2.0 * (vb[2] + vc[2]) + ve[2]),
          x3 + k6 * (v3 + 2.0 * (vb[3] + vc[3]) + ve[3]),
          x4 + k6 * (v4 + 2.0 * (vb[4] + vc[4]) + ve[4]))
    vn = (v0 + k6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
          v1 + k6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
          v2 + k6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
          v3 + k6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
          v4 + k6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]))
    return xn, vn


#: Tilt beyond which the pose parametrization is no longer meaningful [rad] (as the Plant).
_TILT_GUARD = 1.4


class GantryPlant:
    """The 5-DOF machine integrated with classic RK4 in pose space, inputs held per period.

    State: s = (x_g, y_g, alpha, beta, zp) [m, m, rad, rad, m] and its rate. Inputs held
    over ``dt_s``: the gantry axis forces (saturated at gantry_{x,y}_force_max_n), the rod
    forces (saturated at rod_force_max_n) and a tool-tip force [N] (world axes). Gantry
    friction and the rods' end stops act; the gantry's travel is not limited here
    (:attr:`out_of_travel` reports it).
    """

    def __init__(self, params: MachineParams, dt_s: float, substeps: int = 1,
                 state: Any = None, rate: Any = None, end_stops: bool = True,
                 saturate: bool = True, friction: bool = True) -> None:
        """Create the plant at ``state`` (home: gantry at 0, head at home when None).

        Raises:
            ValueError: bad period, substep count or initial state.
        """
        if not (isinstance(dt_s, (int, float)) and isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be a positive finite number, got {dt_s!r}')
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        self.params = params
        self.dynamics = GantryDynamics(params)
        self.dt_s = float(dt_s)
        self.substeps = substeps
        self.end_stops = bool(end_stops)
        self.saturate = bool(saturate)
        self.friction = bool(friction)
        self.steps = 0
        self.time_s = 0.0
        self.saturated_steps = 0
        """Steps in which at least one commanded force was clipped."""
        self.applied_axis_forces: tuple[float, float] = (0.0, 0.0)
        self.applied_rod_forces: Vec = (0.0, 0.0, 0.0)
        self._s: State5 = (0.0, 0.0, 0.0, 0.0, params.home_zp_m)
        self._sd: State5 = (0.0,) * 5
        self.reset(state, rate)

    def reset(self, state: Any = None, rate: Any = None) -> None:
        """Put the plant at a pose-space state and rate (rest when None), time 0."""
        s = (0.0, 0.0, 0.0, 0.0, self.params.home_zp_m) if state is None \
            else _vec5(state, 'state').tolist()
        sd = (0.0,) * 5 if rate is None else _vec5(rate, 'rate').tolist()
        self._s = (float(s[0]), float(s[1]), float(s[2]), float(s[3]), float(s[4]))
        self._sd = (float(sd[0]), float(sd[1]), float(sd[2]), float(sd[3]), float(sd[4]))
        self.steps = 0
        self.time_s = 0.0
        self.saturated_steps = 0

    @property
    def state(self) -> State5:
        """Pose-space state (x_g, y_g, alpha, beta, zp)."""
        return self._s

    @property
    def rate(self) -> State5:
        """Pose-space rate."""
        return self._sd

    def joint_state(self) -> tuple[list[float], list[float]]:
        """Joint positions and rates in JointState order gantry_x, gantry_y, rod_1..rod_3."""
        s, sd = self._s, self._sd
        lengths, _, rates, _ = self.dynamics.kernel.rod_motion(s[2], s[3], s[4], sd[2], sd[3],
                                                               sd[4])
        return [s[0], s[1], *lengths], [sd[0], sd[1], *rates]

    def energy(self) -> float:
        """Kinetic plus potential energy [J] (end stops not included)."""
        return self.dynamics.energy_values(self._s, self._sd)

    @property
    def out_of_travel(self) -> bool:
        """The gantry is outside its travel gantry_{x,y}_{min,max}_m."""
        p, s = self.params, self._s
        return not (p.gantry_x_min_m <= s[0] <= p.gantry_x_max_m
                    and p.gantry_y_min_m <= s[1] <= p.gantry_y_max_m)

    def step(self, axis_forces: Any, rod_forces: Any,
             tip_force: Any = (0.0, 0.0, 0.0)) -> None:
        """Advance one period with the inputs held (``commit(propose(...))``).

        Raises:
            ValueError: an input is not finite or has the wrong length.
            PlantDivergedError: the state became non-finite or tilted beyond the model.
        """
        self.commit(self.propose(axis_forces, rod_forces, tip_force))

    def propose(self, axis_forces: Any, rod_forces: Any,
                tip_force: Any = (0.0, 0.0, 0.0)) -> GantryStep:
        """Integrate one period from the current state without taking it (:meth:`commit`).

        Raises:
            ValueError: an input is not finite or has the wrong length.
            PlantDivergedError: the state became non-finite or tilted beyond the model.
        """
        fx, fy = (float(v) for v in axis_forces)
        f1, f2, f3 = (float(v) for v in rod_forces)
        e1, e2, e3 = (float(v) for v in tip_force)
        if not all(isfinite(v) for v in (fx, fy, f1, f2, f3, e1, e2, e3)):
            raise ValueError('axis, rod and tip forces must be finite')
        commanded = (fx, fy, f1, f2, f3)
        if self.saturate:
            p = self.params
            lx, ly, lr = p.gantry_x_force_max_n, p.gantry_y_force_max_n, p.rod_force_max_n
            fx, fy = min(max(fx, -lx), lx), min(max(fy, -ly), ly)
            f1, f2, f3 = (min(max(f1, -lr), lr), min(max(f2, -lr), lr),
                          min(max(f3, -lr), lr))
        axis, rods, ext = (fx, fy), (f1, f2, f3), (e1, e2, e3)
        h = self.dt_s / self.substeps
        s, sd = self._s, self._sd
        for _ in range(self.substeps):
            s, sd = rk4_step(self.dynamics, s, sd, axis, rods, h, self.friction, ext,
                             self.end_stops)
        if not all(isfinite(v) for v in (*s, *sd)) or abs(s[2]) > _TILT_GUARD \
                or abs(s[3]) > _TILT_GUARD:
            raise PlantDivergedError(f'gantry plant diverged at step {self.steps + 1}: '
                                     f'state {s}, rate {sd}')
        return GantryStep(self.steps, axis, rods, (fx, fy, f1, f2, f3) != commanded, s, sd)

    def commit(self, step: GantryStep) -> None:
        """Take a step made by :meth:`propose` from the current state.

        Raises:
            ValueError: the step was proposed from another state (another step count).
        """
        check_proposed(step.from_step, self.steps)
        self._s, self._sd = step.state, step.rate
        self.applied_axis_forces, self.applied_rod_forces = step.axis_forces, step.rod_forces
        self.saturated_steps += 1 if step.saturated else 0
        self.steps += 1
        self.time_s = self.steps * self.dt_s

    def hold(self) -> None:
        """Advance one period braked: gantry and rods locked where they are, at rest, no
        drive force (the brakes carry the load), sim time advances (as Plant.hold)."""
        self._sd = (0.0,) * 5
        self.applied_axis_forces, self.applied_rod_forces = (0.0, 0.0), (0.0, 0.0, 0.0)
        self.steps += 1
        self.time_s = self.steps * self.dt_s


@dataclass(frozen=True)
class GantryStep:
    """One integrated period of :class:`GantryPlant`, not yet taken."""

    from_step: int
    axis_forces: tuple[float, float]
    """Applied axis forces after saturation [N]."""
    rod_forces: Vec
    """Applied rod forces after saturation [N]."""
    saturated: bool
    state: State5
    """Pose-space state at the period's end."""
    rate: State5
    """Pose-space rate at the period's end."""

"""The 5-DOF (gantry + head) dynamics against independent truths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from headbodies import bodies

from engraver_ros.core import Dynamics, Kinematics, MachineParams
from engraver_ros.core.gantry_dynamics import GantryDynamics, GantryPlant, rk4_step

RNG = np.random.default_rng(20261216)




def kinetic_energy_world(p: MachineParams, s: np.ndarray, sd: np.ndarray,
                         h: float = 1e-6) -> float:
    """Whole-machine kinetic energy from finite-differenced world body motion and the rotors."""
    def world(t: float) -> list[tuple[float, np.ndarray, str, np.ndarray]]:
        st = s + t * sd
        shift = np.array([st[0], st[1], 0.0])
        return [(m, c + shift, k, o) for m, c, k, o in bodies(p, st[2:])]
    before, now, after = world(-h), world(0.0), world(h)
    energy = 0.0
    for (m, c0, kind, o0), (_, _, _, on), (_, c1, _, o1) in zip(before, now, after, strict=True):
        vel = (c1 - c0) / (2 * h)
        energy += 0.5 * m * vel @ vel
        if kind in ('cylinder', 'piston'):
            rod_inertia = (p.cylinder_inertia_kg_m2 if kind == 'cylinder'
                           else p.piston_inertia_kg_m2)
            udot = (o1 - o0) / (2 * h)
            energy += 0.5 * rod_inertia * udot @ udot
        elif kind in ('platform', 'chain'):
            skew = on.T @ ((o1 - o0) / (2 * h))
            w = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
            inertia = np.array(p.platform_inertia_kg_m2 if kind == 'platform'
                               else p.chain_inertia_kg_m2)
            energy += 0.5 * w @ (inertia * w)
    xd, yd = sd[0], sd[1]
    carriage = p.gantry_x_mass_kg + p.static_platform_mass_kg  # the static platform rides on X
    energy += 0.5 * carriage * (xd * xd + yd * yd) + 0.5 * p.gantry_y_mass_kg * yd * yd
    energy += 0.5 * p.gantry_x_motor_inertia_kg_m2 * (2 * math.pi * xd / p.gantry_x_lead_m) ** 2
    energy += 0.5 * p.gantry_y_motor_inertia_kg_m2 * (yd / p.gantry_y_pinion_radius_m) ** 2
    return float(energy)


@pytest.fixture(scope='module')
def gd(rich_params: MachineParams) -> GantryDynamics:
    return GantryDynamics(rich_params)


@pytest.fixture(scope='module')
def states(rich_params: MachineParams) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random reachable pose-space states s = (x_g, y_g, alpha, beta, zp) and rates."""
    kin = Kinematics(rich_params)
    out: States = []
    tilt = 0.8 * rich_params.tilt_max_rad
    while len(out) < 12:
        pose = np.array([RNG.uniform(-tilt, tilt), RNG.uniform(-tilt, tilt),
                         RNG.uniform(rich_params.zp_min_m, rich_params.zp_max_m)])
        if kin.workspace_violation(pose) is not None:
            continue
        s = np.array([RNG.uniform(-0.2, 0.2), RNG.uniform(-0.15, 0.15), *pose])
        sd = RNG.normal(size=5) * [0.4, 0.4, 0.8, 0.8, 0.3]
        out.append((s, sd))
    return out


States = list[tuple[np.ndarray, np.ndarray]]


def to_joint(gd: GantryDynamics, s: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kin = gd.head.kinematics
    lengths = kin.rod_lengths(s[2:])
    rates = kin.rod_jacobian(s[2:]) @ sd[2:]
    return np.array([s[0], s[1], *lengths]), np.array([sd[0], sd[1], *rates])


def joint_states(gd: GantryDynamics, states: list[tuple[np.ndarray, np.ndarray]]
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    return [to_joint(gd, s, sd) for s, sd in states]


# -- the model against the bodies -----------------------------------------------------------


def test_kinetic_energy_matches_world_body_motion(gd: GantryDynamics, states: States) -> None:
    for s, sd in states:
        q, qd = to_joint(gd, s, sd)
        assert gd.kinetic_energy(q, qd) == pytest.approx(
            kinetic_energy_world(gd.params, s, sd), rel=1e-7)


def test_head_moment_matches_bodies_and_its_derivatives(gd: GantryDynamics,
                                                        states: States) -> None:
    p = gd.params

    def moment(x: np.ndarray) -> np.ndarray:
        m = gd.head_moment_values(float(x[0]), float(x[1]), float(x[2]), 0.0, 0.0, 0.0)[0]
        return np.array(list(m))

    total = sum(m for m, _, _, _ in bodies(p, states[0][0][2:]))
    assert gd.head_mass_kg == pytest.approx(total, rel=1e-14)
    for s, sd in states:
        x, v = s[2:], sd[2:]
        direct = np.sum([m * c[:2] for m, c, _, _ in bodies(p, x)], axis=0)
        (mx, my), rows, bias = gd.head_moment_values(*x.tolist(), *v.tolist())
        np.testing.assert_allclose([mx, my], direct, rtol=1e-12, atol=1e-12)
        h = 1e-6
        jac = np.array([(moment(x + h * e) - moment(x - h * e)) / (2 * h) for e in np.eye(3)]).T
        np.testing.assert_allclose(rows, jac, rtol=1e-7, atol=1e-8)
        t = 1e-4
        second = (moment(x + t * v) - 2 * moment(x) + moment(x - t * v)) / t ** 2
        np.testing.assert_allclose(bias, second, rtol=1e-5, atol=1e-5)


def test_mass_matrix_symmetric_positive_definite(gd: GantryDynamics, states: States) -> None:
    for q, _ in joint_states(gd, states):
        m = gd.mass_matrix(q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_gantry_masses_from_parameters(gd: GantryDynamics, states: States) -> None:
    p = gd.params
    head = (p.platform_mass_kg + p.chain_mass_kg + p.payload_mass_kg
            + 3 * (p.cylinder_mass_kg + p.piston_mass_kg))
    mx = p.gantry_x_mass_kg + p.static_platform_mass_kg + head \
        + p.gantry_x_motor_inertia_kg_m2 * (2 * math.pi / p.gantry_x_lead_m) ** 2
    my = (p.gantry_y_mass_kg + p.gantry_x_mass_kg + p.static_platform_mass_kg + head
          + p.gantry_y_motor_inertia_kg_m2 / p.gantry_y_pinion_radius_m ** 2)
    for q, _ in joint_states(gd, states):
        m = gd.mass_matrix(q)
        assert m[0, 0] == pytest.approx(mx, rel=1e-14)
        assert m[1, 1] == pytest.approx(my, rel=1e-14)
        assert m[0, 1] == 0.0


def test_translation_invariance(gd: GantryDynamics, states: States) -> None:
    for q, qd in joint_states(gd, states)[:4]:
        moved = q + np.array([0.1, -0.07, 0.0, 0.0, 0.0])
        for f in (gd.mass_matrix, gd.gravity, gd.potential_energy):
            np.testing.assert_array_equal(f(q), f(moved))
        np.testing.assert_array_equal(gd.coriolis_vector(q, qd), gd.coriolis_vector(moved, qd))


# -- Lagrange's structure -------------------------------------------------------------------


def mass_derivative(gd: GantryDynamics, q: np.ndarray, qd: np.ndarray,
                    h: float = 1e-6) -> np.ndarray:
    return (gd.mass_matrix(q + h * qd) - gd.mass_matrix(q - h * qd)) / (2 * h)


def test_coriolis_obeys_lagrange(gd: GantryDynamics, states: States) -> None:
    """c = M' q' - 1/2 d(q'^T M q')/dq, by finite differences."""
    h = 1e-6
    for q, qd in joint_states(gd, states):
        grad = np.array([(qd @ gd.mass_matrix(q + h * e) @ qd
                          - qd @ gd.mass_matrix(q - h * e) @ qd) / (2 * h) for e in np.eye(5)])
        expected = mass_derivative(gd, q, qd) @ qd - 0.5 * grad
        np.testing.assert_allclose(gd.coriolis_vector(q, qd), expected, rtol=1e-5, atol=1e-5)


def test_coriolis_matrix_skew_property(gd: GantryDynamics, states: States) -> None:
    for q, qd in joint_states(gd, states):
        dm = mass_derivative(gd, q, qd)
        c = gd.coriolis_matrix(q, qd)
        n_matrix = dm - 2.0 * c
        scale = np.abs(dm).max()
        np.testing.assert_allclose(n_matrix, -n_matrix.T, atol=1e-6 * scale)
        np.testing.assert_allclose(c @ qd, gd.coriolis_vector(q, qd), rtol=1e-10, atol=1e-10)


def test_gravity_is_gradient_of_potential(gd: GantryDynamics, states: States) -> None:
    h = 1e-6
    for q, _ in joint_states(gd, states):
        grad = [(gd.potential_energy(q + h * e) - gd.potential_energy(q - h * e)) / (2 * h)
                for e in np.eye(5)]
        g = gd.gravity(q)
        np.testing.assert_allclose(g, grad, rtol=1e-6, atol=1e-5)
        assert g[0] == 0.0 and g[1] == 0.0


def test_power_balance(gd: GantryDynamics, states: States) -> None:
    """dE/dt = q'^T (tau - friction) along the motion the forward dynamics gives."""
    h = 1e-5
    for q, qd in joint_states(gd, states)[:6]:
        tau = RNG.normal(size=5) * [200.0, 200.0, 300.0, 300.0, 300.0] + gd.gravity(q)
        qdd = gd.forward_dynamics(q, qd, tau)

        def energy(t: float, q: np.ndarray = q, qd: np.ndarray = qd,
                   qdd: np.ndarray = qdd) -> float:
            return gd.total_energy(q + t * qd + 0.5 * t * t * qdd, qd + t * qdd)
        rate = (energy(h) - energy(-h)) / (2 * h)
        power = qd @ (tau - gd.friction(qd))
        assert rate == pytest.approx(power, rel=1e-6, abs=1e-5)


def test_forward_and_inverse_dynamics_are_inverses(gd: GantryDynamics, states: States) -> None:
    for q, qd in joint_states(gd, states):
        qdd = RNG.normal(size=5) * [2.0, 2.0, 1.0, 1.0, 1.0]
        tau = gd.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(gd.forward_dynamics(q, qd, tau), qdd, rtol=1e-9, atol=1e-9)
        tau2 = RNG.normal(size=5) * 300.0
        np.testing.assert_allclose(gd.inverse_dynamics(q, qd, gd.forward_dynamics(q, qd, tau2)),
                                   tau2, rtol=1e-9, atol=1e-8)


def test_scalar_pose_space_path_matches_joint_space(gd: GantryDynamics, states: States) -> None:
    """accel_values (Schur complement, pose space) against the joint-space numpy solve."""
    for s, sd in states:
        q, qd = to_joint(gd, s, sd)
        tau = RNG.normal(size=5) * 300.0
        sdd = np.array(gd.accel_values(tuple(s), tuple(sd), (tau[0], tau[1]),
                                       (tau[2], tau[3], tau[4])))
        qdd = gd.forward_dynamics(q, qd, tau)
        _, rows, _, bias = gd.kernel.rod_motion(*s[2:], *sd[2:])
        np.testing.assert_allclose(sdd[:2], qdd[:2], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(np.array(rows) @ sdd[2:] + np.array(bias), qdd[2:],
                                   rtol=1e-8, atol=1e-8)


# -- the head block -------------------------------------------------------------------------


def test_head_block_equals_head_model(gd: GantryDynamics, states: States,
                                      rich_params: MachineParams) -> None:
    head = Dynamics(rich_params)
    for q, qd in joint_states(gd, states):
        terms = head.rod_space(q[2:], qd[2:])
        held = qd.copy()
        held[:2] = 0.0
        m, c, g, _, _ = gd.joint_terms(q, held)
        np.testing.assert_allclose(m[2:, 2:], terms.mass, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c[2:], terms.coriolis, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(g[2:], terms.gravity, rtol=1e-12, atol=1e-12)
        # The gantry's rates add no Coriolis force on the rods (derivation in the module).
        np.testing.assert_allclose(gd.coriolis_vector(q, qd)[2:], terms.coriolis,
                                   rtol=1e-12, atol=1e-12)
        # Gantry held by its axis forces (zero axis acceleration): the head's rod dynamics.
        forces = RNG.normal(size=3) * 300.0 + terms.gravity
        qdd_h = head.rod_forward(q[2:], held[2:], forces)
        tau = gd.inverse_dynamics(q, held, np.array([0.0, 0.0, *qdd_h]))
        np.testing.assert_allclose(tau[2:], forces, rtol=1e-10, atol=1e-9)
        qdd = gd.forward_dynamics(q, held, tau)
        np.testing.assert_allclose(qdd, [0.0, 0.0, *qdd_h], rtol=1e-9, atol=1e-9)


# -- the coupling ---------------------------------------------------------------------------


def test_locked_rods_accelerating_gantry_needs_total_moving_mass(gd: GantryDynamics,
                                                                 states: States) -> None:
    acc = 1.7
    for q, _ in joint_states(gd, states)[:4]:
        rest = np.zeros(5)
        tau = gd.inverse_dynamics(q, rest, np.array([acc, 0.0, 0.0, 0.0, 0.0]),
                                  friction=False)
        assert tau[0] == pytest.approx(gd.x_mass_kg * acc, rel=1e-12)
        assert tau[1] == pytest.approx(0.0, abs=1e-9)
        tau = gd.inverse_dynamics(q, rest, np.array([0.0, acc, 0.0, 0.0, 0.0]),
                                  friction=False)
        assert tau[1] == pytest.approx(gd.y_mass_kg * acc, rel=1e-12)
        # Locked rods: the head moves as one rigid body with the carriage; its linear
        # momentum is m_h times the gantry's rate.
        qd = np.array([0.3, -0.2, 0.0, 0.0, 0.0])
        mom = gd.momentum_xy(q, qd)
        np.testing.assert_allclose(mom, [gd.x_mass_kg * 0.3, gd.y_mass_kg * -0.2], rtol=1e-12)


def _hold_forces(gd: GantryDynamics, s: tuple[float, ...]) -> tuple[float, float, float]:
    q, _ = to_joint(gd, np.array(s), np.zeros(5))
    g = gd.gravity(q)
    return (float(g[2]), float(g[3]), float(g[4]))


def test_gantry_push_swings_head_back_and_conserves_momentum(gd: GantryDynamics) -> None:
    p = gd.params
    s0 = (0.0, 0.0, 0.05, -0.03, p.home_zp_m)
    hold = _hold_forces(gd, s0)
    h = 1e-3
    # 1) An axis force with the rods' forces held: the head's COM lags behind (-x in base_link).
    s, sd = s0, (0.0,) * 5
    com0 = gd.head_moment_values(*s0[2:], 0.0, 0.0, 0.0)[0]
    for _ in range(50):
        s, sd = rk4_step(gd, s, sd, (800.0, 0.0), hold, h, friction=False)
    com1 = gd.head_moment_values(*s[2:], 0.0, 0.0, 0.0)[0]
    assert s[0] > 0.0
    assert com1[0] - com0[0] < -1e-4 * gd.head_mass_kg
    assert abs(com1[1] - com0[1]) < 0.1 * abs(com1[0] - com0[0])
    # 2) No axis force, no friction, a rod force increment: the generalized x, y momenta stay
    # zero (to RK4's truncation: it falls ~16x when the step halves), so the carriage moves
    # opposite to the head's COM (x and y).
    push = (hold[0] + 400.0, hold[1] - 200.0, hold[2])
    drift = {}
    for step, count in ((h, 100), (h / 2, 200)):
        s, sd = s0, (0.0,) * 5
        worst, scale = 0.0, 0.0
        for _ in range(count):
            s, sd = rk4_step(gd, s, sd, (0.0, 0.0), push, step, friction=False)
            _, rows, _ = gd.head_moment_values(*s[2:], *sd[2:])
            head = (float(np.dot(rows[0], sd[2:])), float(np.dot(rows[1], sd[2:])))
            px = gd.x_mass_kg * sd[0] + head[0]
            py = gd.y_mass_kg * sd[1] + head[1]
            worst, scale = max(worst, abs(px), abs(py)), max(scale, *map(abs, head))
        assert worst < 1e-10 * scale, (step, worst, scale)  # of the head's own momentum
        drift[step] = worst
    assert drift[h / 2] < drift[h] / 10.0
    s, sd = s0, (0.0,) * 5
    for _ in range(100):
        s, sd = rk4_step(gd, s, sd, (0.0, 0.0), push, h, friction=False)
    com2 = np.array(gd.head_moment_values(*s[2:], 0.0, 0.0, 0.0)[0])
    shift = (com2 - np.array(com0)) / gd.head_mass_kg  # head COM in base_link
    assert np.abs(shift).max() > 1e-3
    # (m_X - m_h) dx_g + m_h d(world COM x) = 0, world COM x = x_g + shift_x.
    mh = gd.head_mass_kg
    assert s[0] == pytest.approx(-mh * shift[0] / gd.x_mass_kg, rel=1e-7)
    assert s[1] == pytest.approx(-mh * shift[1] / gd.y_mass_kg, rel=1e-7)


def test_energy_drift_is_fourth_order(gd: GantryDynamics) -> None:
    """Frictionless, constant forces: E - F . q is conserved; RK4 drift falls ~16x per halving."""
    p = gd.params
    s0 = (0.02, -0.01, 0.04, 0.02, p.home_zp_m)
    sd0 = (0.2, -0.15, 0.5, -0.4, 0.05)
    hold = _hold_forces(gd, s0)
    axis = (30.0, -20.0)

    def invariant(s: tuple[float, ...], sd: tuple[float, ...]) -> float:
        lengths = gd.kernel.rod_lengths(*s[2:])[0]
        work = axis[0] * s[0] + axis[1] * s[1] + sum(f * ln for f, ln in
                                                     zip(hold, lengths, strict=True))
        return gd.energy_values(s, sd) - work  # type: ignore[arg-type]

    e0 = invariant(s0, sd0)
    drifts = []
    for h in (2e-3, 1e-3):
        s, sd = s0, sd0
        for _ in range(round(0.2 / h)):
            s, sd = rk4_step(gd, s, sd, axis, hold, h, friction=False)
        drifts.append(abs(invariant(s, sd) - e0))
    ratio = drifts[0] / drifts[1]
    assert drifts[1] < 1e-6 * (abs(e0) + 1.0)
    assert 11.0 < ratio < 22.0, (drifts, ratio)


# -- friction -------------------------------------------------------------------------------


def test_coulomb_friction_smooth_and_saturating(gd: GantryDynamics) -> None:
    p = gd.params
    vs = p.gantry_coulomb_velocity_m_s
    # Odd, finite slope c + F_c / v_s at rest (no jump).
    h = 1e-9
    slope = (gd.friction([h, h, 0, 0, 0]) - gd.friction([-h, -h, 0, 0, 0])) / (2 * h)
    assert slope[0] == pytest.approx(p.gantry_x_viscous_n_s_m + p.gantry_x_coulomb_n / vs,
                                     rel=1e-6)
    assert slope[1] == pytest.approx(p.gantry_y_viscous_n_s_m + p.gantry_y_coulomb_n / vs,
                                     rel=1e-6)
    np.testing.assert_array_equal(gd.friction(np.zeros(5)), np.zeros(5))
    for speed in (50 * vs, 0.3):
        f = gd.friction([speed, -speed, 0.4, 0.4, 0.4])
        assert f[0] - p.gantry_x_viscous_n_s_m * speed == pytest.approx(
            p.gantry_x_coulomb_n, rel=1e-12)
        assert f[1] + p.gantry_y_viscous_n_s_m * speed == pytest.approx(
            -p.gantry_y_coulomb_n, rel=1e-12)
        np.testing.assert_array_equal(f[2:], 0.0)
    # Bounded Coulomb part everywhere.
    v = np.linspace(-0.01, 0.01, 201)
    coulomb = [gd.friction([x, 0, 0, 0, 0])[0] - p.gantry_x_viscous_n_s_m * x for x in v]
    assert max(abs(c) for c in coulomb) <= p.gantry_x_coulomb_n


# -- tip force and the plant ----------------------------------------------------------------


def test_tip_force_power_and_scalar_path(gd: GantryDynamics, states: States) -> None:
    """The tip force does work f . v_tip (world tip velocity by finite differences)."""
    h = 1e-5
    for s, sd in states[:6]:
        q, qd = to_joint(gd, s, sd)
        tau = RNG.normal(size=5) * 200.0 + gd.gravity(q)
        f = RNG.normal(size=3) * 150.0
        qdd = gd.forward_dynamics(q, qd, tau, tip_force=f)

        def at(t: float, q: np.ndarray = q, qd: np.ndarray = qd,
               qdd: np.ndarray = qdd) -> tuple[np.ndarray, np.ndarray]:
            return q + t * qd + 0.5 * t * t * qdd, qd + t * qdd
        rate = (gd.total_energy(*at(h)) - gd.total_energy(*at(-h))) / (2 * h)
        v_tip = (gd.tip_position(at(h)[0]) - gd.tip_position(at(-h)[0])) / (2 * h)
        power = qd @ (tau - gd.friction(qd)) + f @ v_tip
        assert rate == pytest.approx(power, rel=1e-6, abs=1e-5)
        np.testing.assert_allclose(gd.inverse_dynamics(q, qd, qdd, tip_force=f), tau,
                                   rtol=1e-9, atol=1e-8)
        sdd = np.array(gd.accel_values(tuple(s), tuple(sd), (tau[0], tau[1]),
                                       (tau[2], tau[3], tau[4]), tip_force=tuple(f)))
        _, rows, _, bias = gd.kernel.rod_motion(*s[2:], *sd[2:])
        np.testing.assert_allclose(sdd[:2], qdd[:2], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(np.array(rows) @ sdd[2:] + np.array(bias), qdd[2:],
                                   rtol=1e-8, atol=1e-8)


def test_gantry_plant_steps_saturates_and_dissipates(rich_params: MachineParams) -> None:
    p = rich_params
    plant = GantryPlant(p, 1e-3, substeps=2)
    gd = plant.dynamics
    s0 = plant.state
    hold = _hold_forces(gd, s0)
    # One plant step = two RK4 substeps of the model.
    s, sd = s0, plant.rate
    for _ in range(2):
        s, sd = rk4_step(gd, s, sd, (100.0, -50.0), hold, 5e-4, True, (0.0, 0.0, 0.0), True)
    plant.step((100.0, -50.0), hold)
    assert plant.state == s and plant.rate == sd
    assert plant.steps == 1 and plant.time_s == pytest.approx(1e-3)
    # Saturation of the axis forces.
    plant.step((1e9, -1e9), hold)
    assert plant.applied_axis_forces == (p.gantry_x_force_max_n, -p.gantry_y_force_max_n)
    # Joint state order: gantry_x, gantry_y, rod_1..rod_3.
    pos, vel = plant.joint_state()
    assert pos[:2] == list(plant.state[:2]) and vel[:2] == list(plant.rate[:2])
    np.testing.assert_allclose(pos[2:], gd.head.kinematics.rod_lengths(plant.state[2:]),
                               rtol=1e-14)
    # Friction dissipates: gantry coasting with the rods held, E - F . L only falls.
    plant.reset(rate=(0.3, -0.2, 0.0, 0.0, 0.0))

    def invariant() -> float:
        lengths = gd.kernel.rod_lengths(*plant.state[2:])[0]
        return plant.energy() - sum(f * ln for f, ln in zip(hold, lengths, strict=True))
    last = invariant()
    for _ in range(40):
        plant.step((0.0, 0.0), hold)
        now = invariant()
        assert now < last
        last = now
    assert abs(plant.rate[0]) < 0.3
    with pytest.raises(ValueError):
        plant.step((math.nan, 0.0), hold)


def test_end_stops_add_the_heads_stop_forces(gd: GantryDynamics) -> None:
    k = gd.kernel
    for z in (gd.params.zp_min_m - 0.08, gd.params.zp_max_m + 0.08):
        s = (0.0, 0.0, 0.05, -0.02, z)
        sd = (0.1, 0.0, 0.2, 0.1, 0.05)
        lengths, _, rates, _ = k.rod_motion(*s[2:], *sd[2:])
        stop = k.stop_forces(lengths, rates)
        assert any(f != 0.0 for f in stop)
        rods = (100.0, 200.0, 300.0)
        with_stops = gd.accel_values(s, sd, (5.0, 6.0), rods, stops=True)
        added = gd.accel_values(s, sd, (5.0, 6.0),
                                (rods[0] + stop[0], rods[1] + stop[1], rods[2] + stop[2]))
        assert with_stops == added

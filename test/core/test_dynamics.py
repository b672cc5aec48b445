"""Dynamics against independent truths: body kinematics, Lagrange's equations, energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import workspace_grid
from headbodies import bodies

from engraver_ros.core import Dynamics, Kinematics, MachineParams, Plant, WorkspaceError

RNG = np.random.default_rng(20261213)




def kinetic_energy_fd(p: MachineParams, x: np.ndarray, v: np.ndarray, h: float = 1e-6) -> float:
    """Kinetic energy from finite-differenced body motion: independent of the model's M."""
    before, now, after = bodies(p, x - h * v), bodies(p, x), bodies(p, x + h * v)
    energy = 0.0
    for (m, c0, kind, o0), (_, _, _, on), (_, c1, _, o1) in zip(before, now, after, strict=True):
        vel = (c1 - c0) / (2 * h)
        energy += 0.5 * m * vel @ vel
        if kind in ('cylinder', 'piston'):
            inertia = p.cylinder_inertia_kg_m2 if kind == 'cylinder' else p.piston_inertia_kg_m2
            udot = (o1 - o0) / (2 * h)
            energy += 0.5 * inertia * udot @ udot  # |omega_perp| = |u'|, no axial spin
        elif kind in ('platform', 'chain'):
            rdot = (o1 - o0) / (2 * h)
            skew = on.T @ rdot  # body angular velocity, skew-symmetric
            w = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
            inertia = np.array(p.platform_inertia_kg_m2 if kind == 'platform'
                               else p.chain_inertia_kg_m2)
            energy += 0.5 * w @ (inertia * w)
    return energy


def potential_energy_direct(p: MachineParams, x: np.ndarray) -> float:
    return sum(m * p.gravity_m_s2 * c[2] for m, c, _, _ in bodies(p, x))


@pytest.fixture(scope='module')
def dyn(rich_params: MachineParams) -> Dynamics:
    return Dynamics(rich_params)


@pytest.fixture(scope='module')
def rich_grid(rich_params: MachineParams) -> list[np.ndarray]:
    return workspace_grid(rich_params)[::3]


def test_kinetic_energy_matches_body_motion(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    for x in rich_grid:
        v = RNG.normal(size=3) * [0.8, 0.8, 0.3]
        assert dyn.kinetic_energy(x, v) == pytest.approx(
            kinetic_energy_fd(dyn.params, x, v), rel=1e-7)


def test_potential_energy_matches_body_heights(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    for x in rich_grid:
        assert dyn.potential_energy(x) == pytest.approx(
            potential_energy_direct(dyn.params, x), rel=1e-12)


def test_mass_matrix_symmetric_positive_definite(params: MachineParams,
                                                 grid: list[np.ndarray]) -> None:
    dyn = Dynamics(params)
    for x in grid:
        m = dyn.mass_matrix(x)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_gravity_is_gradient_of_potential(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    h = 1e-6
    for x in rich_grid:
        grad = [(dyn.potential_energy(x + h * e) - dyn.potential_energy(x - h * e)) / (2 * h)
                for e in np.eye(3)]
        np.testing.assert_allclose(dyn.gravity(x), grad, rtol=1e-7, atol=1e-6)


def mass_derivative(dyn: Dynamics, x: np.ndarray, v: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """dM/dt along v by central differences."""
    return (dyn.mass_matrix(x + h * v) - dyn.mass_matrix(x - h * v)) / (2 * h)


def test_coriolis_vector_obeys_lagrange(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    """c = M' x' - 1/2 d(x'^T M x')/dx, with M' and the gradient by finite differences."""
    h = 1e-6
    for x in rich_grid:
        v = RNG.normal(size=3) * [0.8, 0.8, 0.3]
        grad = np.array([(v @ dyn.mass_matrix(x + h * e) @ v - v @ dyn.mass_matrix(x - h * e) @ v)
                         / (2 * h) for e in np.eye(3)])
        expected = mass_derivative(dyn, x, v) @ v - 0.5 * grad
        np.testing.assert_allclose(dyn.coriolis_vector(x, v), expected, rtol=1e-6, atol=1e-7)


def test_coriolis_matrix_skew_property(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    for x in rich_grid:
        v = RNG.normal(size=3) * [0.8, 0.8, 0.3]
        n_matrix = mass_derivative(dyn, x, v) - 2.0 * dyn.coriolis_matrix(x, v)
        scale = np.abs(mass_derivative(dyn, x, v)).max()
        for _ in range(3):
            r = RNG.normal(size=3)
            assert abs(r @ n_matrix @ r) < 1e-7 * scale * (r @ r)
        # N = M' - 2V is skew-symmetric (Christoffel V), not only on x'.
        np.testing.assert_allclose(n_matrix, -n_matrix.T, atol=1e-7 * scale)
        np.testing.assert_allclose(dyn.coriolis_matrix(x, v) @ v, dyn.coriolis_vector(x, v),
                                   atol=1e-12)


def test_coriolis_vanishes_at_rest(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    for x in rich_grid:
        np.testing.assert_array_equal(dyn.coriolis_matrix(x, np.zeros(3)), np.zeros((3, 3)))
        np.testing.assert_array_equal(dyn.coriolis_vector(x, np.zeros(3)), np.zeros(3))


def test_forward_inverts_inverse(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    for x in rich_grid:
        v, acc = RNG.normal(size=3) * 0.5, RNG.normal(size=3) * 3.0
        f_tip = RNG.normal(size=3) * 300.0
        forces = dyn.inverse(x, v, acc, tip_force=f_tip)
        np.testing.assert_allclose(dyn.forward(x, v, forces, tip_force=f_tip), acc, atol=1e-9)


def test_tip_force_is_virtual_work(dyn: Dynamics) -> None:
    """J_T^T f . dx = f . d(tip): the generalized force does the tip force's work."""
    x, dx = np.array([0.1, -0.2, 0.4]), np.array([1e-6, -2e-6, 3e-6])
    f = np.array([300.0, -500.0, 200.0])
    kin = dyn.kinematics
    work = f @ (kin.pose_to_tip(x + dx / 2) - kin.pose_to_tip(x - dx / 2))
    assert dyn.generalized_tip_force(x, f) @ dx == pytest.approx(work, rel=1e-8)


def test_static_gravity_load_matches_statics(params: MachineParams) -> None:
    """At home, symmetric: each rod carries a third of the vertical load (rod statics)."""
    dyn = Dynamics(params)
    terms = dyn.rod_space(dyn.kinematics.rod_lengths(dyn.kinematics.home_pose()), np.zeros(3))
    assert np.ptp(terms.gravity) < 1e-9
    # Vertical equilibrium: 3 F u_z = -(weight carried); work out the carried weight from the
    # potential energy's derivative along zp (virtual work of all three rods together).
    jz = dyn.kinematics.rod_jacobian(dyn.kinematics.home_pose())[:, 2]
    home_gravity = dyn.gravity(dyn.kinematics.home_pose())
    assert terms.gravity @ jz == pytest.approx(home_gravity[2], rel=1e-12)
    assert terms.gravity[0] < 0.0  # the rods hold the head up in tension


def test_rod_space_consistent_with_pose_space(dyn: Dynamics, rich_grid: list[np.ndarray]) -> None:
    kin = dyn.kinematics
    for x in rich_grid:
        v = RNG.normal(size=3) * 0.5
        lengths, rates, _ = kin.rod_motion(x, v, np.zeros(3))
        terms = dyn.rod_space(lengths, rates)
        np.testing.assert_allclose(terms.pose, x, atol=1e-9)
        np.testing.assert_allclose(terms.pose_rate, v, atol=1e-9)
        assert 0.5 * rates @ terms.mass @ rates == pytest.approx(dyn.kinetic_energy(x, v),
                                                                 rel=1e-9)
        assert np.linalg.eigvalsh(terms.mass).min() > 0.0
        forces = RNG.normal(size=3) * 400.0
        qdd = dyn.rod_forward(lengths, rates, forces)
        xdd = dyn.forward(x, v, forces)
        np.testing.assert_allclose(qdd, kin.rod_motion(x, v, xdd)[2], atol=1e-8)
        np.testing.assert_allclose(dyn.rod_inverse(lengths, rates, qdd), forces, atol=1e-6)


def test_rod_space_skew_property(dyn: Dynamics) -> None:
    kin = dyn.kinematics
    x, v = np.array([0.12, -0.08, 0.38]), np.array([0.5, -0.4, 0.2])
    lengths, rates, _ = kin.rod_motion(x, v, np.zeros(3))
    h = 1e-6
    m_dot = (dyn.rod_space(lengths + h * rates, np.zeros(3)).mass
             - dyn.rod_space(lengths - h * rates, np.zeros(3)).mass) / (2 * h)
    vmat = dyn.rod_coriolis_matrix(lengths, rates)
    n_matrix = m_dot - 2.0 * vmat
    np.testing.assert_allclose(n_matrix, -n_matrix.T, atol=1e-6 * np.abs(m_dot).max())
    np.testing.assert_allclose(vmat @ rates, dyn.rod_space(lengths, rates).coriolis, atol=1e-9)


def energy_drift(params: MachineParams, dt: float, duration: float = 0.25) -> float:
    plant = Plant(params, dt, pose=[0.1, -0.05, 0.33], pose_rate=[0.8, -0.6, 0.1],
                  end_stops=False)
    e0 = plant.energy()
    worst = 0.0
    for _ in range(round(duration / dt)):
        plant.step((0.0, 0.0, 0.0))
        worst = max(worst, abs(plant.energy() - e0))
    return worst


def test_energy_conserved_at_integrator_order(rich_params: MachineParams) -> None:
    """Zero input, no damping: energy drifts only by RK4's error, which shrinks as dt^4."""
    coarse = energy_drift(rich_params, 2e-3)
    fine = energy_drift(rich_params, 1e-3)
    plant = Plant(rich_params, 1e-3, pose=[0.1, -0.05, 0.33], pose_rate=[0.8, -0.6, 0.1])
    scale = abs(plant.energy()) + 1.0
    assert fine < 1e-6 * scale
    assert 12.0 < coarse / fine < 20.0  # 2^4 = 16


def test_power_balance_with_constant_inputs(rich_params: MachineParams) -> None:
    """dE/dt = q'^T tau: with constant forces the energy gained is F . dL + f . d(tip)."""
    forces = np.array([-300.0, -150.0, -250.0])
    f_tip = np.array([120.0, -80.0, 40.0])
    plant = Plant(rich_params, 1e-3, pose=[0.05, 0.05, 0.36], pose_rate=[0.2, -0.3, 0.05],
                  end_stops=False)
    e0, l0, t0 = plant.energy(), plant.rod_state()[0], plant.tip_state()[0]
    for _ in range(200):
        plant.step(forces, f_tip)
    work = forces @ (plant.rod_state()[0] - l0) + f_tip @ (plant.tip_state()[0] - t0)
    assert abs(work) > 1.0  # the test is not vacuous
    assert plant.energy() - e0 == pytest.approx(work, rel=1e-8, abs=1e-8)


@pytest.mark.parametrize('method', ['mass_matrix', 'gravity', 'potential_energy'])
def test_bad_pose_names_argument(dyn: Dynamics, method: str) -> None:
    with pytest.raises(ValueError, match='pose must have shape'):
        getattr(dyn, method)([0.0, 0.3])
    with pytest.raises(ValueError, match='pose must be finite'):
        getattr(dyn, method)([0.0, math.inf, 0.3])


def test_bad_dynamics_inputs(dyn: Dynamics) -> None:
    x = [0.0, 0.0, 0.35]
    with pytest.raises(ValueError, match='pose_rate'):
        dyn.coriolis_vector(x, [0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match='rod_forces'):
        dyn.forward(x, [0, 0, 0], [1.0, 2.0])
    with pytest.raises(ValueError, match='tip_force'):
        dyn.forward(x, [0, 0, 0], [0, 0, 0], tip_force='push')
    with pytest.raises(ValueError, match='rates'):
        dyn.rod_space(Kinematics(dyn.params).rod_lengths(x), [0.0, 0.0])


def test_rod_inverse_values_inverts_the_rod_forward(dyn: Dynamics,
                                                    rich_grid: list[np.ndarray]) -> None:
    """The plain-float inverse dynamics (the laws' path) against the matrix route."""
    kin = dyn.kinematics
    for x in rich_grid:
        v = RNG.normal(size=3) * 0.5
        lengths, rates, _ = kin.rod_motion(x, v, np.zeros(3))
        forces = RNG.normal(size=3) * 400.0
        qdd = dyn.rod_forward(lengths, rates, forces)
        tau = dyn.rod_inverse_values(tuple(lengths.tolist()), tuple(rates.tolist()),
                                     tuple(qdd.tolist()))
        np.testing.assert_allclose(tau, forces, atol=1e-6)
        zero = (0.0, 0.0, 0.0)
        np.testing.assert_allclose(dyn.rod_inverse_values(tuple(lengths.tolist()), zero, zero),
                                   dyn.rod_space(lengths, np.zeros(3)).gravity, rtol=1e-10)


def test_rod_inverse_values_refuses_impossible_lengths(dyn: Dynamics) -> None:
    with pytest.raises(WorkspaceError, match='rod lengths'):
        dyn.rod_inverse_values((0.05, 0.05, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

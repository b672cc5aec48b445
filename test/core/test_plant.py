"""The RK4 plant: free motion against closed forms, limits, guards and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core import (
    ComputedTorque,
    Dynamics,
    Kinematics,
    MachineParams,
    Plant,
    PlantDivergedError,
    RodReference,
    RodState,
)


def weightless(**kw: float) -> MachineParams:
    return MachineParams(gravity_m_s2=0.0, **kw)


def test_free_fall_of_the_extension() -> None:
    """Rods and bodies massless but a platform point mass on the axis: zp'' = g exactly."""
    p = MachineParams(cylinder_mass_kg=0.0, piston_mass_kg=0.0, cylinder_inertia_kg_m2=0.0,
                      piston_inertia_kg_m2=0.0, platform_inertia_kg_m2=(0.1, 0.1, 0.1))
    plant = Plant(p, 1e-3, pose=[0.0, 0.0, 0.3], end_stops=False)
    for _ in range(100):
        plant.step((0.0, 0.0, 0.0))
    t = plant.time_s
    assert t == pytest.approx(0.1)
    assert plant.pose[2] == pytest.approx(0.3 + 0.5 * p.gravity_m_s2 * t * t, rel=1e-12)
    assert plant.pose_rate[2] == pytest.approx(p.gravity_m_s2 * t, rel=1e-12)
    np.testing.assert_allclose(plant.pose[:2], 0.0, atol=1e-15)


def test_rest_is_an_equilibrium_with_gravity_forces(params: MachineParams) -> None:
    dyn = Dynamics(params)
    kin = dyn.kinematics
    pose = np.array([0.1, -0.1, 0.4])
    forces = dyn.rod_space(kin.rod_lengths(pose), np.zeros(3)).gravity
    plant = Plant(params, 1e-3, pose=pose)
    for _ in range(500):
        plant.step(forces)
    np.testing.assert_allclose(plant.pose, pose, atol=1e-10)


def test_hold_of_inputs_over_the_period(params: MachineParams) -> None:
    """One step of dt equals `substeps` steps of dt/substeps with the same held input."""
    a = Plant(params, 1e-3, substeps=4, pose=[0.05, 0.0, 0.35])
    b = Plant(params, 0.25e-3, pose=[0.05, 0.0, 0.35])
    a.step((-100.0, -300.0, -200.0), (50.0, 0.0, 0.0))
    for _ in range(4):
        b.step((-100.0, -300.0, -200.0), (50.0, 0.0, 0.0))
    np.testing.assert_array_equal(a.pose, b.pose)
    assert a.time_s == pytest.approx(b.time_s)


def test_force_saturation(params: MachineParams) -> None:
    plant = Plant(params, 1e-3)
    plant.step((1e6, 0.0, -1e6))
    assert plant.applied_forces == (params.rod_force_max_n, 0.0, -params.rod_force_max_n)
    assert plant.saturated_steps == 1
    plant.step((0.0, 0.0, 0.0))
    assert plant.saturated_steps == 1


def test_end_stops_hold_the_stroke(params: MachineParams) -> None:
    """With no actuator force the head falls; the end stops catch it near the stroke end."""
    plant = Plant(params, 1e-3)
    for _ in range(2000):
        plant.step((0.0, 0.0, 0.0))
    lengths, rates = plant.rod_state()
    assert np.all(lengths > params.rod_length_max_m)
    assert np.all(lengths < params.rod_length_max_m + 2e-3)  # stiff stop: small penetration
    assert np.abs(rates).max() < 1e-3
    free = Plant(params, 1e-3, end_stops=False)
    for _ in range(300):
        free.step((0.0, 0.0, 0.0))
    assert free.rod_state()[0].min() > params.rod_length_max_m + 0.05


def test_tip_state_matches_kinematics(params: MachineParams) -> None:
    kin = Kinematics(params)
    pose, rate = np.array([0.1, 0.2, 0.4]), np.array([0.3, -0.2, 0.1])
    plant = Plant(params, 1e-3, pose=pose, pose_rate=rate)
    tip, vel = plant.tip_state()
    np.testing.assert_allclose(tip, kin.pose_to_tip(pose), atol=1e-15)
    np.testing.assert_allclose(vel, kin.tip_jacobian(pose) @ rate, atol=1e-15)
    _, rates = plant.rod_state()
    np.testing.assert_allclose(rates, kin.rod_jacobian(pose) @ rate, atol=1e-15)


def test_divergence_is_reported(params: MachineParams) -> None:
    """The paper's Kd = 6000 1/s as computed torque at 1 kHz is unstable: the plant says so."""
    kin = Kinematics(params)
    law = ComputedTorque(2000.0, 6000.0, model=Dynamics(params))
    plant = Plant(params, 1e-3, pose=[0.01, 0.0, 0.35], end_stops=False, saturate=False)
    ref = RodReference.of(kin.rod_lengths(kin.home_pose()))
    with pytest.raises(PlantDivergedError, match='plant state diverged at t = '):
        for _ in range(1000):
            lengths, rates = plant.rod_state()
            plant.step(law.command(ref, RodState(lengths, rates)))


def test_reset_and_time(params: MachineParams) -> None:
    plant = Plant(params, 1e-3)
    plant.reset([0.0, 0.0, 0.4], time_s=2.0)
    for _ in range(10):
        plant.step((0.0, 0.0, 0.0))
    assert plant.time_s == pytest.approx(2.01)
    assert plant.steps == 10


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'dt_s': 0.0}, 'dt_s must be finite and > 0'),
    ({'dt_s': 1e-3, 'substeps': 0}, 'substeps must be an integer >= 1'),
    ({'dt_s': 1e-3, 'pose': [0.0, 0.0]}, 'pose must have shape'),
    ({'dt_s': 1e-3, 'pose_rate': [0.0, math.nan, 0.0]}, 'pose_rate must be finite'),
])
def test_bad_construction(params: MachineParams, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Plant(params, **kwargs)


def test_bad_step_input_names_argument_and_keeps_state(params: MachineParams) -> None:
    plant = Plant(params, 1e-3)
    plant.step((-200.0, -200.0, -200.0))
    before = plant.pose.copy()
    with pytest.raises(ValueError, match='rod_forces must be finite'):
        plant.step((math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match='rod_forces must have shape'):
        plant.step((0.0, 0.0))
    with pytest.raises(ValueError, match='tip_force must be finite'):
        plant.step((0.0, 0.0, 0.0), (0.0, math.inf, 0.0))
    np.testing.assert_array_equal(plant.pose, before)
    assert plant.steps == 1


def test_propose_then_commit_is_a_step_bit_for_bit(params: MachineParams) -> None:
    """The realtime plant integrates ahead (propose) and takes the step at the tick."""
    stepped, proposed = Plant(params, 1e-3), Plant(params, 1e-3)
    for k in range(200):
        forces = (-300.0 + 2e4 * math.sin(0.05 * k), 150.0 * math.cos(0.1 * k), -50.0)
        tip = (200.0 * math.sin(0.02 * k), 0.0, 30.0)
        stepped.step(forces, tip)
        step = proposed.propose(forces, tip)
        assert proposed.steps == k  # not taken yet
        proposed.commit(step)
    assert proposed.steps == stepped.steps == 200
    assert proposed.pose.tolist() == stepped.pose.tolist()
    assert proposed.pose_rate.tolist() == stepped.pose_rate.tolist()
    assert proposed.applied_forces == stepped.applied_forces
    assert proposed.saturated_steps == stepped.saturated_steps > 0
    assert proposed.time_s == stepped.time_s


def test_commit_refuses_a_step_proposed_from_another_state(params: MachineParams) -> None:
    plant = Plant(params, 1e-3)
    stale = plant.propose((0.0, 0.0, 0.0))
    plant.step((0.0, 0.0, 0.0))
    pose = plant.pose.tolist()
    with pytest.raises(ValueError, match='proposed at step 0, the plant is at 1'):
        plant.commit(stale)
    assert plant.pose.tolist() == pose and plant.steps == 1

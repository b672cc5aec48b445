"""Control laws against closed-form behaviour: error dynamics, sag, model error, sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core import (
    LAW_NAMES,
    PD,
    Circle,
    ComputedTorque,
    ControllerConfig,
    Dynamics,
    Hold,
    Kinematics,
    MachineParams,
    PDGravity,
    Plant,
    RodReference,
    RodState,
    discrete_loop_radius,
    gain_margin,
    make_law,
    simulate,
)


def run_hold(params: MachineParams, law, q_ref: np.ndarray, start_pose: np.ndarray,
             dt: float, duration: float) -> tuple[np.ndarray, np.ndarray, Plant]:
    """Hold a rod reference from a start pose; return times and rod errors q_d - q."""
    plant = Plant(params, dt, pose=start_pose)
    ref = RodReference.of(q_ref)
    times, errors = [], []
    for k in range(round(duration / dt)):
        lengths, rates = plant.rod_state()
        times.append(k * dt)
        errors.append(q_ref - lengths)
        plant.step(law.command(ref, RodState(lengths, rates)))
    return np.array(times), np.array(errors), plant


def test_computed_torque_realizes_designed_error_dynamics(params: MachineParams) -> None:
    """Exact model: e'' + Kd e' + Kp e = 0 per rod; compare with the analytic solution."""
    kp, kd = 400.0, 20.0  # wn = 20 rad/s, zeta = 0.5
    wn, zeta = math.sqrt(kp), kd / (2.0 * math.sqrt(kp))
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    kin = Kinematics(params)
    start = np.array([0.03, -0.02, 0.36])
    q_ref = kin.rod_lengths([0.0, 0.0, 0.35])
    e0 = q_ref - kin.rod_lengths(start)
    deviations = []
    for dt in (2e-4, 1e-4):
        law = ComputedTorque(kp, kd, model=Dynamics(params))
        t, e, _ = run_hold(params, law, q_ref, start, dt, 0.5)
        env = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                        * np.sin(wd * t))
        analytic = env[:, None] * e0[None, :]
        deviations.append(np.abs(e - analytic).max())
    assert deviations[1] < 2e-3 * np.abs(e0).max()
    # the remaining difference is the sampling (zero-order hold) and shrinks with dt
    assert 1.6 < deviations[0] / deviations[1] < 2.4


def test_pd_at_rest_sags_by_gravity_over_kp(params: MachineParams) -> None:
    kp, kd = 2.0e5, 4.0e3  # stiff enough to settle within the run
    kin, dyn = Kinematics(params), Dynamics(params)
    q_ref = kin.rod_lengths(kin.home_pose())
    _, _, plant = run_hold(params, PD(kp, kd), q_ref, kin.home_pose(), 1e-3, 1.5)
    lengths, rates = plant.rod_state()
    gravity = dyn.rod_space(lengths, np.zeros(3)).gravity
    np.testing.assert_allclose(q_ref - lengths, gravity / kp, rtol=1e-6)
    assert np.all(q_ref - lengths < 0.0)  # tension: the rods sag longer
    assert np.abs(rates).max() < 1e-9


def test_pd_gravity_has_no_sag(params: MachineParams) -> None:
    kp, kd = 2.0e5, 4.0e3
    kin = Kinematics(params)
    q_ref = kin.rod_lengths([0.05, -0.05, 0.36])
    law = PDGravity(kp, kd, model=Dynamics(params))
    _, e, _ = run_hold(params, law, q_ref, kin.home_pose(), 1e-3, 1.5)
    assert np.abs(e[-1]).max() < 1e-10


def test_computed_torque_with_mass_error_steady_state(params: MachineParams) -> None:
    """With a 20 % heavy model the rest error is (M^ Kp)^-1 (G - G^), in closed form."""
    kp, kd = 400.0, 40.0
    kin = Kinematics(params)
    model = Dynamics(params.scaled(1.2))
    q_ref = kin.rod_lengths(kin.home_pose())
    _, e, plant = run_hold(params, ComputedTorque(kp, kd, model=model), q_ref,
                           kin.home_pose(), 1e-3, 2.0)
    lengths, _ = plant.rod_state()
    true_g = Dynamics(params).rod_space(lengths, np.zeros(3)).gravity
    hat = model.rod_space(lengths, np.zeros(3))
    expected = np.linalg.solve(hat.mass * kp, true_g - hat.gravity)
    np.testing.assert_allclose(e[-1], expected, rtol=1e-6)
    assert np.abs(e[-1]).max() > 1e-4  # a real, not vanishing, error


def test_computed_torque_with_mass_error_tracks_with_bounded_error(params: MachineParams) -> None:
    circle = Circle(radius_m=0.05, period_s=2.0)
    kin = Kinematics(params)
    start = kin.tip_to_pose(circle.start())
    errors = {}
    for scale in (1.0, 1.2):
        config = ControllerConfig(law='computed_torque', mass_scale=scale)
        result = simulate(params, config.make_law(params), circle, 2.0, start_pose=start)
        errors[scale] = np.linalg.norm(result.tip_error, axis=1)[500:].max()
    assert errors[1.0] < 1e-4
    assert errors[1.0] < errors[1.2] < 5e-3


def test_law_outputs_equal_their_equations(params: MachineParams) -> None:
    dyn = Dynamics(params)
    kin = Kinematics(params)
    q = kin.rod_lengths([0.05, 0.02, 0.37])
    qd = np.array([0.01, -0.02, 0.005])
    ref = RodReference.of(q + np.array([0.002, -0.001, 0.003]), [0.02, 0.0, -0.01],
                          [0.1, -0.2, 0.3])
    state = RodState.of(q, qd)
    kp, kd = np.array([1000.0, 1100.0, 1200.0]), np.array([50.0, 60.0, 70.0])
    e, ed = ref.positions - q, ref.velocities - qd
    terms = dyn.rod_space(q, qd)
    np.testing.assert_allclose(PD(kp, kd).command(ref, state), kp * e + kd * ed)
    np.testing.assert_allclose(PDGravity(kp, kd, model=dyn).command(ref, state),
                               kp * e + kd * ed + terms.gravity)
    np.testing.assert_allclose(ComputedTorque(kp, kd, model=dyn).command(ref, state),
                               terms.mass @ (ref.accelerations + kd * ed + kp * e)
                               + terms.coriolis + terms.gravity)


def test_saturation(params: MachineParams) -> None:
    law = PD(1e6, 0.0, force_limit_n=500.0)
    ref = RodReference.of([0.4, 0.3, 0.35])
    out = law.command(ref, RodState.of([0.3, 0.4, 0.35], [0, 0, 0]))
    np.testing.assert_allclose(out, [500.0, -500.0, 0.0])
    np.testing.assert_allclose(law.unsaturated, [1e5, -1e5, 0.0])


def test_make_law_and_errors(params: MachineParams) -> None:
    dyn = Dynamics(params)
    for name in LAW_NAMES:
        assert make_law(name, 1.0, 1.0, model=dyn).name == name
    with pytest.raises(ValueError, match='law must be one of pd, pd_gravity, computed_torque'):
        make_law('lqr', 1.0, 1.0)
    with pytest.raises(ValueError, match='model is required'):
        make_law('computed_torque', 1.0, 1.0)
    with pytest.raises(ValueError, match='kp must be >= 0'):
        PD(-1.0, 1.0)
    with pytest.raises(ValueError, match='kd must have shape'):
        PD(1.0, [1.0, 2.0])
    with pytest.raises(ValueError, match='kp must be finite'):
        PD([1.0, math.nan, 1.0], 1.0)
    with pytest.raises(ValueError, match='kd must be a number or 3 numbers'):
        PD(1.0, 'stiff')
    with pytest.raises(ValueError, match='force_limit_n'):
        PD(1.0, 1.0, force_limit_n=0.0)
    with pytest.raises(ValueError, match='reference.positions'):
        RodReference.of([0.3, 0.3])
    with pytest.raises(ValueError, match='state.velocities must be finite'):
        RodState.of([0.3, 0.3, 0.3], [0.0, math.nan, 0.0])


def test_describe_names_units() -> None:
    assert 'N/m' in PD(1, 2).describe()
    assert '1/s^2' in ComputedTorque(1, 2, model=Dynamics(MachineParams())).describe()


def jury_stable(kp: float, kd: float, dt: float) -> bool:
    """Closed form for a unit double integrator under sampled PD: Kp dt / 2 < Kd < 2 / dt."""
    return kp * dt / 2.0 < kd < 2.0 / dt


def test_discrete_loop_radius_matches_closed_form() -> None:
    dt, kp = 1e-3, 2000.0
    eye = np.eye(3)
    for kd in (1.0, 1.2, 50.0, 1990.0, 2010.0, 6000.0):
        radius = discrete_loop_radius('computed_torque', kp, kd, dt, 30.0 * eye)
        assert (radius < 1.0) == jury_stable(kp, kd, dt), kd
        c1, c0 = kp * dt * dt / 2 + kd * dt - 2.0, kp * dt * dt / 2 - kd * dt + 1.0
        assert radius == pytest.approx(np.abs(np.roots([1.0, c1, c0])).max(), rel=1e-9)
    # the paper's gains as computed torque at 1 kHz are unstable
    assert discrete_loop_radius('computed_torque', 2000.0, 6000.0, dt, eye) > 1.0
    # PD on mass m behaves like computed torque with gains divided by m
    m = 25.0
    assert discrete_loop_radius('pd', 2000.0, 6000.0, dt, m * eye) == pytest.approx(
        discrete_loop_radius('computed_torque', 2000.0 / m, 6000.0 / m, dt, m * eye))
    with pytest.raises(ValueError, match='law must be one of'):
        discrete_loop_radius('pid', 1.0, 1.0, dt, eye)
    with pytest.raises(ValueError, match='dt_s'):
        discrete_loop_radius('pd', 1.0, 1.0, 0.0, eye)


def delayed_radius(kp: float, kd: float, dt: float) -> float:
    """Closed form, one period of delay on a unit double integrator: the roots of
    z (z - 1)^2 + Kp dt^2 (z + 1) / 2 + Kd dt (z - 1)."""
    return float(np.abs(np.roots([1.0, -2.0, 1.0 + kp * dt * dt / 2 + kd * dt,
                                  kp * dt * dt / 2 - kd * dt])).max())


def test_gain_margin_matches_closed_forms() -> None:
    dt, mass = 1e-3, np.diag([30.0, 40.0, 50.0])
    for kp, kd in ((2000.0, 89.44), (16000.0, 253.0), (64000.0, 506.0)):
        # no delay: Jury's Kd s dt < 2
        assert gain_margin('computed_torque', kp, kd, dt, mass) == pytest.approx(
            2.0 / (kd * dt), rel=1e-8)
        # one period of delay: the cubic's largest root reaches 1 at the margin
        s = gain_margin('computed_torque', kp, kd, dt, mass, delay_steps=1)
        assert 1.0 < s < 2.0 / (kd * dt)
        assert delayed_radius(0.999 * s * kp, 0.999 * s * kd, dt) < 1.0 \
            < delayed_radius(1.001 * s * kp, 1.001 * s * kd, dt)
        assert discrete_loop_radius('computed_torque', kp, kd, dt, mass, 1) == pytest.approx(
            delayed_radius(kp, kd, dt), rel=1e-9)
    # unstable as set (the paper's Kd at 1 kHz): no margin
    assert gain_margin('computed_torque', 2000.0, 6000.0, dt, mass) == 0.0
    # PD on mass m: the margin of computed torque with the gains divided by m
    m = 25.0
    assert gain_margin('pd', 2000.0, 6000.0, dt, m * np.eye(3), delay_steps=1) == \
        pytest.approx(gain_margin('computed_torque', 80.0, 240.0, dt, mass, delay_steps=1),
                      rel=1e-8)
    with pytest.raises(ValueError, match='delay_steps'):
        discrete_loop_radius('pd', 1.0, 1.0, dt, mass, -1)


def test_hold_trajectory_through_simulate_matches_run_hold(params: MachineParams) -> None:
    """The core loop and a hand loop agree step for step (same law, same plant)."""
    kin = Kinematics(params)
    tip = kin.pose_to_tip([0.02, 0.01, 0.36])
    law = ControllerConfig(law='pd_gravity').make_law(params)
    result = simulate(params, law, Hold(tip), 0.2)
    law2 = ControllerConfig(law='pd_gravity').make_law(params)
    _, e, _ = run_hold(params, law2, kin.rod_lengths(kin.tip_to_pose(tip)), kin.home_pose(),
                       1e-3, 0.2)
    np.testing.assert_array_equal(result.rod_reference - result.rod_lengths, e)

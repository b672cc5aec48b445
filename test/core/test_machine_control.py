"""The machine's joint-space laws (core/machine_control.py) and loop (core/machine_simulate.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core.gantry_dynamics import GantryDynamics, GantryPlant
from engraver_ros.core.kinematics import WorkspaceError
from engraver_ros.core.machine_control import (
    MACHINE_DEFAULT_GAINS,
    JointReference,
    JointState,
    MachineComputedTorque,
    MachinePD,
    MachinePDGravity,
    machine_force_limits,
    make_machine_law,
)
from engraver_ros.core.machine_kinematics import MachineKinematics
from engraver_ros.core.machine_simulate import simulate_machine, tool_trajectory
from engraver_ros.core.params import MachineParams
from engraver_ros.core.scenario import DEFAULT_GAINS, ControllerConfig
from engraver_ros.core.simulate import simulate
from engraver_ros.core.trajectory import Circle, Line

PARAMS = MachineParams()


def _home_joints() -> np.ndarray:
    return MachineKinematics(PARAMS, 'tcp').joints_of_tool([0.0, 0.0, -0.5])


def test_gains_broadcast_and_defaults() -> None:
    law = MachinePD(3.0, [1, 2, 3, 4, 5])
    assert law.kp.tolist() == [3.0] * 5
    assert law.kd.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    ct = make_machine_law('computed_torque', PARAMS)
    assert ct.kp.tolist() == [2000.0] * 2 + [8000.0] * 3  # the gantry's, the rods'
    np.testing.assert_allclose(ct.kd[:2], 2.0 * math.sqrt(2000.0))
    assert ct.kd[2:].tolist() == [89.4] * 3
    # the rods' defaults are the head's
    assert tuple(ct.kp[2:]) + tuple(ct.kd[2:]) == (DEFAULT_GAINS['computed_torque'][0],) * 3 \
        + (DEFAULT_GAINS['computed_torque'][1],) * 3
    pd = make_machine_law('pd', PARAMS)
    assert pd.kp[2:].tolist() == [2000.0] * 3 and pd.kd[2:].tolist() == [6000.0] * 3
    assert pd.kp.tolist() == list(MACHINE_DEFAULT_GAINS['pd'][0])
    with pytest.raises(ValueError, match='kp must be >= 0'):
        MachinePD(-1.0, 1.0)
    with pytest.raises(ValueError, match='kd must have shape'):
        MachinePD(1.0, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='model is required'):
        MachineComputedTorque(1.0, 1.0)
    with pytest.raises(ValueError, match='model is required'):
        MachinePDGravity(1.0, 1.0)
    with pytest.raises(ValueError, match='law must be one of'):
        make_machine_law('lqr', PARAMS)


def test_pd_equals_its_equation() -> None:
    kp, kd = np.array([1e5, 2e5, 1e3, 2e3, 3e3]), np.array([1e3, 2e3, 10.0, 20.0, 30.0])
    law = MachinePD(kp, kd)
    q = _home_joints()
    qd = np.array([0.01, -0.02, 0.003, 0.0, -0.001])
    ref = JointReference.of(q + np.array([1e-3, -2e-3, 1e-4, 2e-4, -3e-4]),
                            [0.02, 0.0, 0.0, 0.01, 0.0])
    tau = law.command(ref, JointState.of(q, qd))
    np.testing.assert_allclose(tau, kp * (ref.positions - q) + kd * (ref.velocities - qd),
                               rtol=1e-14)


def test_computed_torque_commands_the_error_dynamics_exactly() -> None:
    """With its own model, M^-1 (tau - c - G - F) = u = q''_d + Kd e' + Kp e."""
    dyn = GantryDynamics(PARAMS)
    kp, kd = np.array([900.0, 1000.0, 1100.0, 1200.0, 1300.0]), np.full(5, 60.0)
    law = MachineComputedTorque(kp, kd, model=dyn)
    q = MachineKinematics(PARAMS, 'tcp').joints_of_tool([0.05, -0.03, -0.48], 0.05, -0.08)
    qd = np.array([0.05, -0.03, 0.01, -0.02, 0.005])
    ref = JointReference.of(q + np.array([1e-3, -1e-3, 2e-4, -1e-4, 3e-4]),
                            [0.04, -0.02, 0.0, -0.01, 0.01], [0.3, -0.2, 0.1, 0.0, -0.1])
    tau = law.command(ref, JointState.of(q, qd))
    u = ref.accelerations + kd * (ref.velocities - qd) + kp * (ref.positions - q)
    np.testing.assert_array_equal(law.acceleration_command, u)
    np.testing.assert_allclose(dyn.forward_dynamics(q, qd, tau), u, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tau, dyn.inverse_dynamics(q, qd, u), rtol=1e-14)


def test_computed_torque_error_follows_the_closed_form() -> None:
    """Perfect model, hold reference, initial error e0, e0' = 0, critically damped w:
    e(t) = e0 (1 + w t) exp(-w t). The 10 kHz zero-order hold lags the loop by about half a
    period: deviation ~ max|e'| dt / 2 = (|e0| w / e) dt / 2 = 7e-7 m for |e0| = 2 mm
    (measured 6.3e-7 m, 3.2e-4 of |e0|), bounded here by 1e-3 |e0|."""
    w = 20.0
    rate = 10000.0
    law = MachineComputedTorque(w * w, 2.0 * w, model=GantryDynamics(PARAMS),
                                force_limits_n=machine_force_limits(PARAMS))
    plant = GantryPlant(PARAMS, 1.0 / rate)
    q0 = np.array(plant.joint_state()[0])
    e0 = np.array([2e-3, -1e-3, 1e-3, -2e-3, 1.5e-3])
    ref = JointReference.of(q0 + e0)
    errs = []
    times = np.arange(3000) / rate
    for _ in times:
        q, qd = plant.joint_state()
        errs.append(ref.positions - np.array(q))
        tau = law.command(ref, JointState.of(q, qd))
        plant.step(tau[:2], tau[2:])
    expected = e0 * ((1.0 + w * times) * np.exp(-w * times))[:, None]
    dev = np.abs(np.array(errs) - expected).max()
    assert dev < 1e-3 * np.abs(e0).max(), dev
    assert np.abs(np.array(errs)[-1]).max() < 0.05 * np.abs(e0).max()


def test_pd_gravity_holds_the_machine_at_rest() -> None:
    law = make_machine_law('pd_gravity', PARAMS)
    plant = GantryPlant(PARAMS, 1e-3)
    q0, _ = plant.joint_state()
    ref = JointReference.of(q0)
    for _ in range(500):
        q, qd = plant.joint_state()
        tau = law.command(ref, JointState.of(q, qd))
        plant.step(tau[:2], tau[2:])
    q, qd = plant.joint_state()
    assert np.abs(np.array(q) - q0).max() < 1e-10
    assert np.abs(qd).max() < 1e-9
    np.testing.assert_allclose(tau[2:], GantryDynamics(PARAMS).gravity(q)[2:], rtol=1e-6)
    assert tau[:2].tolist() == pytest.approx([0.0, 0.0], abs=1e-3)
    # PD alone sags under the head's weight
    pd = make_machine_law('pd', PARAMS)
    plant = GantryPlant(PARAMS, 1e-3)
    for _ in range(200):
        q, qd = plant.joint_state()
        tau = pd.command(ref, JointState.of(q, qd))
        plant.step(tau[:2], tau[2:])
    assert np.abs(np.array(plant.joint_state()[0]) - q0).max() > 1e-3


@pytest.mark.parametrize('joint', range(5))
def test_saturation_at_each_joints_limit(joint: int) -> None:
    limits = machine_force_limits(PARAMS)
    assert limits.tolist() == [PARAMS.gantry_x_force_max_n, PARAMS.gantry_y_force_max_n,
                               PARAMS.rod_force_max_n, PARAMS.rod_force_max_n,
                               PARAMS.rod_force_max_n]
    law = make_machine_law('pd', PARAMS, kp=1e6, kd=0.0)
    q = _home_joints()
    for sign in (1.0, -1.0):
        ref = q.copy()
        ref[joint] += sign * 0.1  # 1e5 N asked
        tau = law.command(JointReference.of(ref), JointState.of(q, np.zeros(5)))
        expected = np.zeros(5)
        expected[joint] = sign * limits[joint]
        np.testing.assert_array_equal(tau, expected)
        assert law.unsaturated[joint] == pytest.approx(sign * 1e5)


def test_nan_efforts_are_refused() -> None:
    law = MachinePD(1.0, 1.0, force_limits_n=machine_force_limits(PARAMS))
    nan = (math.nan, 0.0, 0.0, 0.0, 0.0)
    zero = (0.0,) * 5
    with pytest.raises(ValueError, match='joint efforts must not be NaN'):
        law.command_values(nan, zero, zero, zero, zero)
    with pytest.raises(ValueError, match='must be finite'):
        JointState.of([math.nan, 0, 0, 0, 0], np.zeros(5))
    with pytest.raises(ValueError, match='force_limits_n must be > 0'):
        MachinePD(1.0, 1.0, force_limits_n=[1, 1, 0, 1, 1])


# 300 mm in X at 50 mm/s (0.5 m/s^2 ramps), at 0.46 m depth: the head alone reaches only
# |X| <= 0.175 m there (its rod stroke; checked with MachineKinematics('head_only') on a
# 5 mm grid), the line ends at X = 0.2 m (inside the gantry's +-0.25 m travel).
LINE = Line([-0.1, 0.0, -0.46], [0.2, 0.0, -0.46], feed_m_s=0.05, accel_m_s2=0.5)
LINE_START = [-0.1, 0.0, 0.0, 0.0, 0.31]  # gantry x, y, alpha, beta, zp: tip at start


def test_tcp_line_beyond_the_heads_reach_converges() -> None:
    """Computed torque, exact model, 1 kHz: the reference starts at the plant's state, so
    the only error is the zero-order hold's at the ramps' acceleration steps (measured
    4.3 um peak at 0.5 m/s^2, 1 ms, just after the last step); it decays as
    (1 + w t) exp(-w t), w = 44.7 1/s: in the cruise after 1 s it is at rounding level
    (measured 6.5e-16 m, bound 1e-9 m), the ramps' transients stay below 1e-5 m, and 0.28 s
    after the end it is 3.6e-10 m (bound 1e-9 m)."""
    duration = LINE.duration_s + 0.3
    res = simulate_machine(PARAMS, make_machine_law('computed_torque', PARAMS),
                           tool_trajectory(LINE), duration, mode='tcp',
                           start_state=LINE_START)
    err = np.linalg.norm(res.tip_error, axis=1)
    cruise = (res.time_s >= 1.0) & (res.time_s < LINE.duration_s - LINE._t_acc)
    assert err[cruise].max() < 1e-9
    assert err[res.time_s >= 1.0].max() < 1e-5
    assert err[-1] < 1e-9
    assert res.joints[-1, 0] == pytest.approx(0.2, abs=1e-8)  # the gantry carried it
    assert abs(res.joints[:, 1]).max() < 1e-9
    assert np.abs(res.efforts[:, 0]).max() > 10.0
    # pd_gravity follows too, with the lag of its gains under the gantry-head coupling
    # (measured 0.86 mm peak in the first 1.5 s, 0.45 mm after 1 s)
    pdg = simulate_machine(PARAMS, make_machine_law('pd_gravity', PARAMS),
                           tool_trajectory(LINE), 1.5, mode='tcp', start_state=LINE_START)
    assert np.linalg.norm(pdg.tip_error, axis=1).max() < 2e-3


def test_head_only_line_beyond_the_reach_is_refused() -> None:
    start = MachineKinematics(PARAMS, 'head_only').head_pose_of_tool(LINE.start())[0]
    with pytest.raises(WorkspaceError, match='head_only.*outside the workspace'):
        simulate_machine(PARAMS, make_machine_law('pd', PARAMS), tool_trajectory(LINE),
                         LINE.duration_s, mode='head_only', start_state=start)


@pytest.mark.parametrize('name', ['pd', 'pd_gravity', 'computed_torque'])
def test_head_only_circle_equals_the_head_loop_bit_for_bit(name: str) -> None:
    duration = 1.0
    head = simulate(PARAMS, ControllerConfig().make_law(PARAMS, name), Circle(), duration)
    machine = simulate_machine(PARAMS, make_machine_law(name, PARAMS),
                               tool_trajectory(Circle()), duration, mode='head_only')
    np.testing.assert_array_equal(machine.rod_lengths, head.rod_lengths)
    np.testing.assert_array_equal(machine.rod_forces, head.rod_forces)
    np.testing.assert_array_equal(machine.joint_reference[:, 2:], head.rod_reference)
    np.testing.assert_allclose(machine.tip, head.tip, atol=1e-12)
    assert np.all(machine.joints[:, :2] == 0.0)

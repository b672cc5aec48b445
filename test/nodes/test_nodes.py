"""The nodes in one process: each against the core, parameters, bad input, lockstep."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosutil import (
    isolated_env,
    machine_overrides,
    ros_context,
    spin_until,
    tap_plant,
    unique_domain,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from engraver_ros.contract import stamp_ns, step_stamp
from engraver_ros.core import (
    DEFAULT_GAINS,
    Circle,
    ControllerConfig,
    Kinematics,
    MachineParams,
    RodReference,
    RodState,
    TipSample,
    UniformRandom,
    simulate,
)
from engraver_ros.nodes.controller import Controller
from engraver_ros.nodes.diagnostics import Diagnostics
from engraver_ros.nodes.inverse_kinematics import InverseKinematics
from engraver_ros.nodes.messages import joint_reference_msg, joint_state, tip_reference_msg
from engraver_ros.nodes.plant_simulator import PlantSimulator
from engraver_ros.nodes.qos import DATA_QOS, LOCKSTEP_QOS, REFERENCE_QOS
from engraver_ros.nodes.runner import serve_deadline
from engraver_ros.nodes.stamps import to_time
from engraver_ros.nodes.trajectory_generator import TrajectoryGenerator

REPO = Path(__file__).resolve().parents[2]
MACHINE = MachineParams()
#: config/machine.yaml as overrides: a node needs every machine value from a file
MACHINE_FILE = machine_overrides()
KIN = Kinematics(MACHINE)


def five(values: object) -> list[float]:
    """A head-only value of the five joints: the clamped gantry's 0, then the three rods'."""
    return [0.0, 0.0, *(float(v) for v in values)]  # type: ignore[attr-defined]


def ref5(ref: RodReference) -> tuple[list[float], list[float], list[float]]:
    """A rod reference as the five joints' (positions, rates, accelerations)."""
    return five(ref.positions), five(ref.velocities), five(ref.accelerations)


@pytest.mark.graph
def test_inverse_kinematics_equals_core_and_refuses_unreachable() -> None:
    with ros_context() as (ctx, ex):
        ik = InverseKinematics(context=ctx, parameter_overrides=MACHINE_FILE)
        tap = Node('tap', context=ctx)
        pub = tap.create_publisher(MultiDOFJointTrajectory, 'tip/reference', REFERENCE_QOS)
        got: list[JointTrajectory] = []
        tap.create_subscription(JointTrajectory, 'joint_reference', got.append, REFERENCE_QOS)
        ex.add_node(ik)
        ex.add_node(tap)
        assert spin_until(ex, lambda: ik.count_publishers('tip/reference') >= 1)
        circle = Circle()
        samples = [circle.sample(t) for t in (0.0, 0.5, 1.0)]
        samples.append(TipSample(1.5, np.array([0.0, 0.0, -1.5]), np.zeros(3), np.zeros(3)))
        samples.append(TipSample(2.0, np.array([0.0, math.nan, -0.5]), np.zeros(3), np.zeros(3)))
        for k, s in enumerate(samples):
            pub.publish(tip_reference_msg(step_stamp(k, 1000.0), s))
        # the NaN reference at step 4 is dropped before its stamp counts: a valid one
        # with the same stamp still passes; then a far-future stamp is dropped
        pub.publish(tip_reference_msg(step_stamp(4, 1000.0), samples[0]))
        pub.publish(tip_reference_msg(step_stamp(10**6, 1000.0), samples[0]))
        pub.publish(tip_reference_msg(step_stamp(5, 1000.0), samples[1]))
        assert spin_until(ex, lambda: len(got) == 6)
        for msg, s in zip(got[:3], samples[:3], strict=True):
            q, qd, qdd = KIN.rod_motion_from_tip(s.position, s.velocity, s.acceleration)
            point = msg.points[0]
            np.testing.assert_array_equal(point.positions, five(q))
            np.testing.assert_array_equal(point.velocities, five(qd))
            np.testing.assert_array_equal(point.accelerations, five(qdd))
        # an unreachable reference is not passed on: the last reachable one is held
        last = np.array(got[2].points[0].positions)
        np.testing.assert_allclose(got[3].points[0].positions, last, atol=1e-12)
        assert list(got[3].points[0].velocities) == [0.0] * 5
        assert [stamp_ns(m.header.stamp) for m in got] == [step_stamp(k, 1000.0)
                                                           for k in range(6)]
        np.testing.assert_array_equal(got[4].points[0].positions, got[0].points[0].positions)
        np.testing.assert_array_equal(got[5].points[0].positions, got[1].points[0].positions)
        assert ik.diagnostics.counters['rejected_unreachable'] == 1
        assert ik.diagnostics.counters['dropped_bad_reference'] == 1
        assert ik.diagnostics.counters['dropped_bad_reference_out_of_window'] == 1
        ik.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_inverse_kinematics_keeps_its_references_until_its_readers_match() -> None:
    """A volatile reader of rclpy's default QoS, matched after the references came, gets
    them all from the first: the IK sends nothing before ``wait_for_readers`` match."""
    with ros_context() as (ctx, ex):
        ik = InverseKinematics(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('wait_for_readers', value=1)])
        tap = Node('tap', context=ctx)
        pub = tap.create_publisher(MultiDOFJointTrajectory, 'tip/reference', REFERENCE_QOS)
        ex.add_node(ik)
        ex.add_node(tap)
        circle = Circle()
        for k in range(5):
            pub.publish(tip_reference_msg(step_stamp(k, 1000.0), circle.sample(k / 1000.0)))
        assert spin_until(ex, lambda: ik.diagnostics.counters['converted'] == 5)
        assert ik.held is not None and len(ik.held) == 5
        got: list[JointTrajectory] = []
        tap.create_subscription(JointTrajectory, 'joint_reference', got.append, 10)
        assert spin_until(ex, lambda: len(got) == 5)
        assert [stamp_ns(m.header.stamp) for m in got] == [step_stamp(k, 1000.0)
                                                           for k in range(5)]
        q, _, _ = KIN.rod_motion_from_tip(*(getattr(circle.sample(0.0), f) for f in
                                            ('position', 'velocity', 'acceleration')))
        np.testing.assert_array_equal(got[0].points[0].positions, five(q))
        ik.destroy_node()
        tap.destroy_node()


def controller_roundtrip(law: str, overrides: list[Parameter] | None = None):
    """Send one reference and one state to a controller; return the node and its command."""
    ctx_manager = ros_context()
    ctx, ex = ctx_manager.__enter__()
    node = Controller(context=ctx, parameter_overrides=[*MACHINE_FILE,
                                                        Parameter('controller.law', value=law),
                                                        *(overrides or [])])
    tap = Node('tap', context=ctx)
    ref_pub = tap.create_publisher(JointTrajectory, 'joint_reference', REFERENCE_QOS)
    state_pub = tap.create_publisher(JointState, 'joint_states', DATA_QOS)
    got: list[JointState] = []
    tap.create_subscription(JointState, 'rod_forces/command', got.append, LOCKSTEP_QOS)
    ex.add_node(node)
    ex.add_node(tap)
    assert spin_until(ex, lambda: node.count_publishers('joint_states') >= 1
                      and node.count_publishers('joint_reference') >= 1
                      and tap.count_subscribers('rod_forces/command') >= 1)
    return ctx_manager, ex, node, tap, ref_pub, state_pub, got


@pytest.mark.graph
@pytest.mark.parametrize('law', ['pd', 'pd_gravity', 'computed_torque'])
def test_controller_equals_core_law(law: str) -> None:
    cm, ex, node, tap, ref_pub, state_pub, got = controller_roundtrip(law)
    try:
        q = KIN.rod_lengths([0.05, -0.03, 0.37])
        ref = RodReference.of(q + 0.002, [0.01, -0.02, 0.0], [0.1, 0.2, -0.3])
        state = RodState.of(q, [0.005, 0.0, -0.01])
        stamp = step_stamp(5, 1000.0)
        ref_pub.publish(joint_reference_msg(stamp, ref5(ref)))
        state_pub.publish(joint_state(stamp, five(state.positions), five(state.velocities)))
        assert spin_until(ex, lambda: len(got) == 1)
        expected = ControllerConfig(law=law).make_law(MACHINE).command(ref, state)
        np.testing.assert_array_equal(got[0].effort, five(expected))
        assert stamp_ns(got[0].header.stamp) == stamp
        assert node.diagnostics.counters['force_limited_commands'] == 0
        # extending at 5 m/s against the reference: clipped at the force limit, and counted
        far = RodState.of(q, [5.0, 5.0, 5.0])
        stamp = step_stamp(6, 1000.0)
        ref_pub.publish(joint_reference_msg(stamp, ref5(ref)))
        state_pub.publish(joint_state(stamp, five(far.positions), five(far.velocities)))
        assert spin_until(ex, lambda: len(got) == 2)
        assert max(abs(f) for f in got[1].effort) == MACHINE.rod_force_max_n
        assert node.diagnostics.counters['force_limited_commands'] == 1
    finally:
        node.destroy_node()
        tap.destroy_node()
        cm.__exit__(None, None, None)


@pytest.mark.graph
def test_controller_switches_law_at_run_time_and_refuses_bad_values() -> None:
    cm, ex, node, tap, ref_pub, state_pub, got = controller_roundtrip('pd')
    try:
        q = KIN.rod_lengths(KIN.home_pose())
        ref, state = RodReference.of(q + 0.001), RodState.of(q, [0.0, 0.0, 0.0])
        bad = node.set_parameters_atomically([Parameter('controller.law', value='lqr')])
        assert not bad.successful and 'controller.law must be one of' in bad.reason
        bad = node.set_parameters_atomically([Parameter('controller.pd.kp',
                                                        value=[1.0, -2.0, 3.0])])
        assert not bad.successful and 'controller.pd.kp must be >= 0' in bad.reason
        bad = node.set_parameters_atomically([Parameter('controller.pd.kd', value=[1.0, 2.0])])
        assert not bad.successful and 'needs 3 values' in bad.reason
        for k, law in enumerate(['pd', 'computed_torque']):
            ok = node.set_parameters_atomically([Parameter('controller.law', value=law)])
            assert ok.successful
            stamp = step_stamp(k + 1, 1000.0)
            ref_pub.publish(joint_reference_msg(stamp, ref5(ref)))
            state_pub.publish(joint_state(stamp, five(state.positions), five(state.velocities)))
            assert spin_until(ex, lambda n=k: len(got) == n + 1)
            expected = ControllerConfig(law=law).make_law(MACHINE).command(ref, state)
            np.testing.assert_array_equal(got[-1].effort, five(expected))
        assert node.diagnostics.values['law'] == 'computed_torque'
        assert node.diagnostics.values['law_since_step'] == '2'
        # a gain change applies from the next command, too
        assert node.set_parameters_atomically([Parameter('controller.computed_torque.kp',
                                                         value=[100.0] * 3)]).successful
        stamp = step_stamp(3, 1000.0)
        ref_pub.publish(joint_reference_msg(stamp, ref5(ref)))
        state_pub.publish(joint_state(stamp, five(state.positions), five(state.velocities)))
        assert spin_until(ex, lambda: len(got) == 3)
        config = ControllerConfig(law='computed_torque',
                                  gains={**ControllerConfig().gains,
                                         'computed_torque': (
                                             [100.0] * 3,
                                             [DEFAULT_GAINS['computed_torque'][1]] * 3)})
        np.testing.assert_allclose(got[-1].effort,
                                   five(config.make_law(MACHINE).command(ref, state)), rtol=1e-12)
    finally:
        node.destroy_node()
        tap.destroy_node()
        cm.__exit__(None, None, None)


@pytest.mark.graph
def test_controller_drops_bad_states_and_waits_for_a_late_reference() -> None:
    cm, ex, node, tap, ref_pub, state_pub, got = controller_roundtrip(
        'pd', [Parameter('reference_timeout_s', value=0.2)])
    try:
        q = KIN.rod_lengths(KIN.home_pose())
        state_pub.publish(joint_state(step_stamp(1, 1000.0), five([math.nan, 0.3, 0.3]),
                                      five([0, 0, 0])))
        bad_names = joint_state(step_stamp(2, 1000.0), five(q), five([0, 0, 0]))
        bad_names.name = ['a', 'b']
        state_pub.publish(bad_names)
        counters = node.diagnostics.counters
        assert spin_until(ex, lambda: counters.get('dropped_bad_state_non_finite') == 1
                          and counters.get('dropped_bad_state_length_mismatch') == 1)
        assert got == []
        # a state whose reference is late: no command, however long it waits (never a
        # substitute); the wait is reported as ERROR and counted once
        state_pub.publish(joint_state(step_stamp(3, 1000.0), five(q), five([0, 0, 0])))
        assert spin_until(ex, lambda: node.diagnostics.counters['late_references'] == 1,
                          timeout_s=20.0)
        assert node.diagnostics.level == 'ERROR'
        assert 'waiting for joint_reference' in node.diagnostics.message
        spin_until(ex, lambda: False, timeout_s=0.3)
        assert got == [] and node.diagnostics.counters['late_references'] == 1
        # stray states meanwhile (far future, between steps, old) change nothing
        state_pub.publish(joint_state(step_stamp(10**6, 1000.0), five(q), five([0, 0, 0])))
        state_pub.publish(joint_state(step_stamp(4, 1000.0) - 1, five(q), five([0, 0, 0])))
        state_pub.publish(joint_state(step_stamp(2, 1000.0), five(q), five([0, 0, 0])))
        counters = node.diagnostics.counters
        assert spin_until(ex, lambda: counters.get('dropped_bad_state_out_of_window') == 1
                          and counters.get('dropped_bad_state_off_grid') == 1
                          and counters.get('dropped_bad_state_old_stamp') == 1)
        # the reference comes: the waiting state is answered with the law's own forces
        ref = RodReference.of(q + 0.001)
        ref_pub.publish(joint_reference_msg(step_stamp(3, 1000.0), ref5(ref)))
        assert spin_until(ex, lambda: len(got) == 1)
        assert stamp_ns(got[0].header.stamp) == step_stamp(3, 1000.0)
        expected = ControllerConfig(law='pd').make_law(MACHINE).command(
            ref, RodState.of(q, np.zeros(3)))
        np.testing.assert_array_equal(got[0].effort, five(expected))
        assert node.diagnostics.level == 'OK'
        assert node.diagnostics.counters['commands'] == 1
    finally:
        node.destroy_node()
        tap.destroy_node()
        cm.__exit__(None, None, None)


@pytest.mark.graph
def test_controller_drops_undecodable_bytes_and_out_of_order_references() -> None:
    cm, ex, node, tap, ref_pub, state_pub, got = controller_roundtrip('pd')
    try:
        state_pub.publish(b'\x00\x01\x00\x00\xff\xff\xff\x7f')  # CDR header, then garbage
        assert spin_until(ex, lambda: node.diagnostics.counters.get('dropped_undecodable') == 1)
        q = KIN.rod_lengths(KIN.home_pose())
        ref_pub.publish(joint_reference_msg(step_stamp(5, 1000.0), ref5(RodReference.of(q))))
        ref_pub.publish(joint_reference_msg(step_stamp(4, 1000.0), ref5(RodReference.of(q + 0.01))))
        assert spin_until(ex, lambda: node.diagnostics.counters.get(
            'dropped_bad_reference_old_stamp') == 1)
        assert list(node.references) == [step_stamp(5, 1000.0)]
        assert got == []
    finally:
        node.destroy_node()
        tap.destroy_node()
        cm.__exit__(None, None, None)


@pytest.mark.graph
def test_status_changes_are_logged_when_they_happen_and_per_step_ones_throttled() -> None:
    """Every change of the status is logged at once, even 1 ms after the last; a status
    that names the step (``throttle``) at most once per LOG_PERIOD_S at one level."""
    with ros_context() as (ctx, _):
        node = Node('logger_test', context=ctx)
        diag = Diagnostics(node)
        lines: list[tuple[str, str]] = []

        class Log:
            def error(self, text: str) -> None:
                lines.append(('ERROR', text))

            def warning(self, text: str) -> None:
                lines.append(('WARN', text))

            def info(self, text: str) -> None:
                lines.append(('INFO', text))

        node.get_logger = Log  # type: ignore[method-assign]
        diag.set('OK', 'waiting for joint_states')
        time.sleep(0.001)
        diag.set('OK', 'commanding')
        assert lines == [('INFO', 'waiting for joint_states'), ('INFO', 'commanding')]
        lines.clear()
        for k in range(100):
            diag.set('ERROR', f'zero force at step {k}', throttle=True)
        diag.set('OK', 'commanding again')
        assert lines == [('ERROR', 'zero force at step 0'), ('INFO', 'commanding again')]
        assert diag.message == 'commanding again'
        node.destroy_node()


@pytest.mark.graph
def test_a_refusal_is_explained_at_once_and_a_flood_of_them_logged_once_per_second(
        capfd: pytest.CaptureFixture[str]) -> None:
    """The first refused command of each kind: an ERROR line naming the topic, its
    publisher, the stamp and the reason, and the same text on /diagnostics at once; a
    flood of the same kind is counted, logged at most once per second, and changes
    nothing."""
    from diagnostic_msgs.msg import DiagnosticArray

    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('start_delay_s', value=0.0)])
        tap, states, cmd = tap_plant(ctx, ex, plant)
        statuses: list[DiagnosticArray] = []
        tap.create_subscription(DiagnosticArray, '/diagnostics', statuses.append, 100)
        assert spin_until(ex, lambda: len(states) == 1)
        feed_forward = joint_state(step_stamp(0, 1000.0), efforts=[5.0, 0.0, 1.0, 2.0, 3.0])
        flood_start = time.monotonic()
        for _ in range(300):
            cmd.publish(feed_forward)
        counters = plant.diagnostics.counters
        key = 'dropped_bad_command_clamped_gantry'
        assert spin_until(ex, lambda: counters.get(key) == 300)
        flood_s = time.monotonic() - flood_start  # [s] however long a loaded machine takes

        def explained() -> list[str]:
            return [kv.value for m in statuses for st in m.status
                    if st.hardware_id == 'plant_simulator'
                    for kv in st.values if kv.key == f'first {key}']

        # on the next status (they come every 0.5 s), never only when the run ends
        assert spin_until(ex, lambda: bool(explained()), timeout_s=10.0)
        assert not plant.finished
        text = explained()[0]
        assert text.startswith('rod_forces/command from /tap stamped 0.0000 s (0 ns): ')
        assert 'the gantry is clamped' in text
        assert plant.plant.steps == 0 and len(states) == 1  # nothing moved
        # the three rods by name, in another order: taken
        by_name = JointState(name=['rod_3', 'rod_1', 'rod_2'], effort=[3.0, 1.0, 2.0])
        by_name.header.stamp = to_time(step_stamp(0, 1000.0))
        cmd.publish(by_name)
        assert spin_until(ex, lambda: len(states) == 2)
        assert list(states[1].effort) == [0.0, 0.0, 1.0, 2.0, 3.0]
        log = capfd.readouterr().err
        errors = [line for line in log.splitlines() if f'counted as {key}' in line]
        assert len(errors) == 1 and errors[0].startswith('[ERROR]')
        assert f'refused {text}' in errors[0]
        # one line a second at most, however long the flood took
        assert log.count(f'messages refused so far ({key})') <= 1 + int(flood_s)
        plant.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
@pytest.mark.realtime
@pytest.mark.alone
def test_a_realtime_plant_waits_for_its_first_command_and_does_not_brake() -> None:
    """Realtime: the ticks before the first command (the controller answers the first
    state) take no step and no brake; the first command starts the steps."""
    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('mode', value='realtime'),
            Parameter('start_delay_s', value=0.0), Parameter('command_timeout_s', value=1.0)])
        tap, states, cmd = tap_plant(ctx, ex, plant)
        assert spin_until(ex, lambda: plant.running and len(states) == 1)
        spin_until(ex, lambda: False, timeout_s=0.3)  # 300 ticks are due meanwhile
        assert plant.plant.steps == 0 and not plant.braking
        assert plant.diagnostics.counters['braked_steps'] == 0
        assert plant.diagnostics.level == 'OK'
        cmd.publish(joint_state(step_stamp(0, 1000.0), efforts=five([0.0, 0.0, 0.0])))
        assert spin_until(ex, lambda: plant.plant.steps >= 1)
        assert plant.diagnostics.counters['braked_steps'] == 0
        plant.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_a_joining_controller_renews_its_history_reader_until_a_state_comes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A controller whose history reader gets nothing while joint_states has a publisher
    (eProsima/Fast-DDS#3822: a late joiner the history did not reach) makes the reader
    anew every JOIN_RENEW_S, counted; a state then is answered as ever, and once one has
    come it renews no more."""
    from engraver_ros.nodes import controller as controller_module

    monkeypatch.setattr(controller_module, 'JOIN_RENEW_S', 0.3)
    with ros_context() as (ctx, ex):
        ctrl = Controller(context=ctx, parameter_overrides=[*MACHINE_FILE])
        tap = Node('tap', context=ctx)
        ex.add_node(ctrl)
        ex.add_node(tap)
        counters = ctrl.diagnostics.counters
        spin_until(ex, lambda: False, timeout_s=0.6)
        assert counters.get('join_reader_renewals', 0) == 0  # no publisher: nothing to join
        pub = tap.create_publisher(JointState, 'joint_states', DATA_QOS)
        assert spin_until(ex, lambda: counters.get('join_reader_renewals', 0) >= 2,
                          timeout_s=10.0)
        assert not ctrl.started
        pub.publish(joint_state(step_stamp(5, 1000.0), five([0.3751] * 3), [0.0] * 5,
                                [0.0] * 5))
        assert spin_until(ex, lambda: ctrl.started, timeout_s=10.0)
        assert ctrl.state_gate.last == step_stamp(5, 1000.0)
        renewals = counters['join_reader_renewals']
        spin_until(ex, lambda: False, timeout_s=1.0)  # three JOIN_RENEW_S
        assert counters['join_reader_renewals'] == renewals
        ctrl.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_a_controller_waiting_for_a_reference_renews_its_reference_reader_until_one_comes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A state waits for its reference, and no reference has come while joint_reference
    has a publisher (a joiner the inverse kinematics' history did not reach): the reader is
    made anew every JOIN_RENEW_S, counted, never without a publisher; the reference then
    is answered as ever, and once one has come it renews no more."""
    from engraver_ros.nodes import controller as controller_module

    monkeypatch.setattr(controller_module, 'JOIN_RENEW_S', 0.3)
    with ros_context() as (ctx, ex):
        ctrl = Controller(context=ctx, parameter_overrides=[*MACHINE_FILE])
        tap = Node('tap', context=ctx)
        state_pub = tap.create_publisher(JointState, 'joint_states', DATA_QOS)
        got: list[JointState] = []
        tap.create_subscription(JointState, 'rod_forces/command', got.append, LOCKSTEP_QOS)
        ex.add_node(ctrl)
        ex.add_node(tap)
        counters = ctrl.diagnostics.counters
        q = KIN.rod_lengths([0.0, 0.0, 0.37])
        stamp = step_stamp(5, 1000.0)
        state_pub.publish(joint_state(stamp, five(q), [0.0] * 5))
        assert spin_until(ex, lambda: ctrl.pending is not None, timeout_s=10.0)
        spin_until(ex, lambda: False, timeout_s=1.0)  # three JOIN_RENEW_S
        assert counters.get('reference_reader_renewals', 0) == 0  # no publisher
        ref_pub = tap.create_publisher(JointTrajectory, 'joint_reference', REFERENCE_QOS)
        assert spin_until(ex, lambda: counters.get('reference_reader_renewals', 0) >= 2,
                          timeout_s=10.0)
        assert not got
        ref = RodReference.of(q, [0.0] * 3, [0.0] * 3)
        ref_pub.publish(joint_reference_msg(stamp, ref5(ref)))
        assert spin_until(ex, lambda: len(got) == 1, timeout_s=10.0)
        assert stamp_ns(got[0].header.stamp) == stamp
        renewals = counters['reference_reader_renewals']
        spin_until(ex, lambda: False, timeout_s=1.0)
        assert counters['reference_reader_renewals'] == renewals
        ctrl.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_a_late_command_is_counted_when_it_comes_though_the_watchdog_never_ran() -> None:
    """Lockstep: a command that comes more than late_after_s after its state is counted
    late when it is taken, also when the watchdog timer did not run meanwhile (a starved
    process; here it is cancelled): late once, and the run goes on with it."""
    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('late_after_s', value=0.2),
            Parameter('start_delay_s', value=0.0)])
        watchdogs = [t for t in plant.timers if t.callback == plant.watchdog]
        assert len(watchdogs) == 1
        watchdogs[0].cancel()
        tap, states, cmd = tap_plant(ctx, ex, plant)
        assert spin_until(ex, lambda: len(states) == 1)
        spin_until(ex, lambda: False, timeout_s=0.5)  # 2.5 late_after_s
        counters = plant.diagnostics.counters
        assert counters['late_commands'] == 0  # nobody looked
        cmd.publish(joint_state(step_stamp(0, 1000.0), efforts=five([0.0] * 3)))
        assert spin_until(ex, lambda: len(states) == 2)
        assert counters['late_commands'] == 1
        cmd.publish(joint_state(step_stamp(1, 1000.0), efforts=five([0.0] * 3)))
        assert spin_until(ex, lambda: len(states) == 3)
        assert counters['late_commands'] == 1 and plant.diagnostics.level == 'OK'
        plant.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_a_held_plant_takes_no_step_until_released_and_cannot_be_held_again() -> None:
    """hold_start (bringup's): ready, the plant still publishes no state until the hold is
    released through its parameters; then it starts; holding it again is refused with
    the reason."""
    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('start_delay_s', value=0.2),
            Parameter('hold_start', value=True)])
        tap, states, _ = tap_plant(ctx, ex, plant)
        assert spin_until(ex, lambda: plant.ready_since is not None)
        spin_until(ex, lambda: False, timeout_s=1.0)  # five times start_delay_s
        assert states == [] and not plant.running
        assert plant.diagnostics.message.startswith('waiting for')
        same = plant.set_parameters_atomically([Parameter('hold_start', value=True)])
        assert same.successful  # held already: nothing changes
        released = plant.set_parameters_atomically([Parameter('hold_start', value=False)])
        assert released.successful and released.reason == ''
        assert spin_until(ex, lambda: len(states) == 1)
        assert stamp_ns(states[0].header.stamp) == 0 and plant.running
        again = plant.set_parameters_atomically([Parameter('hold_start', value=True)])
        assert not again.successful
        assert again.reason == ('hold_start can only be released (set false): a hold is '
                                'for the start only, and this plant is running')
        plant.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_plant_lockstep_drops_bad_commands_and_waits_then_fails_without_commands() -> None:
    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE,
            Parameter('late_after_s', value=0.2), Parameter('liveness_timeout_s', value=1.5),
            Parameter('start_delay_s', value=0.0)])
        tap, states, cmd = tap_plant(ctx, ex, plant)
        assert spin_until(ex, lambda: len(states) == 1)
        hold = -228.22397814
        cmd.publish(joint_state(step_stamp(0, 1000.0), efforts=five([hold] * 3)))
        assert spin_until(ex, lambda: len(states) == 2)
        assert stamp_ns(states[1].header.stamp) == step_stamp(1, 1000.0)
        np.testing.assert_allclose(states[1].effort, five([hold] * 3))
        cmd.publish(joint_state(step_stamp(1, 1000.0), efforts=five([math.nan, 0.0, 0.0])))
        cmd.publish(joint_state(step_stamp(7, 1000.0), efforts=five([0.0, 0.0, 0.0])))
        cmd.publish(joint_state(step_stamp(0, 1000.0), efforts=five([0.0, 0.0, 0.0])))
        counters = plant.diagnostics.counters
        assert spin_until(ex, lambda: counters.get('dropped_bad_command_non_finite') == 1
                          and counters.get('dropped_future_command') == 1
                          and counters.get('dropped_stale_command') == 1)
        # a late command: reported (WARN, counted once), sim time does not move
        assert spin_until(ex, lambda: counters['late_commands'] == 1, timeout_s=20.0)
        assert plant.diagnostics.level == 'WARN' and 'waiting for' in plant.diagnostics.message
        assert len(states) == 2 and plant.plant.steps == 1
        # it comes: lockstep goes on with it
        cmd.publish(joint_state(step_stamp(1, 1000.0), efforts=five([hold] * 3)))
        assert spin_until(ex, lambda: len(states) == 3)
        assert plant.diagnostics.level == 'OK'
        # no command any more: after the liveness deadline the run ends, loudly
        assert spin_until(ex, lambda: plant.finished, timeout_s=20.0)
        assert plant.diagnostics.level == 'ERROR'
        assert plant.diagnostics.message.startswith('failed: no rod_forces/command stamped')
        assert len(states) == 3 and plant.plant.steps == 2
        assert counters['braked_steps'] == 0
        cmd.publish(joint_state(step_stamp(2, 1000.0), efforts=five([hold] * 3)))
        spin_until(ex, lambda: False, timeout_s=0.3)
        assert plant.plant.steps == 2
        plant.destroy_node()
        tap.destroy_node()


def run_graph_in_process(duration_s: float, overrides: list[Parameter]) -> np.ndarray:
    with ros_context() as (ctx, ex):
        nodes = [TrajectoryGenerator(context=ctx, parameter_overrides=[*MACHINE_FILE, *overrides]),
                 InverseKinematics(context=ctx, parameter_overrides=MACHINE_FILE),
                 Controller(context=ctx, parameter_overrides=MACHINE_FILE),
                 PlantSimulator(context=ctx, parameter_overrides=[
                     *MACHINE_FILE, *overrides, Parameter('start_delay_s', value=0.0)])]
        states: list[JointState] = []
        nodes[0].create_subscription(JointState, 'joint_states', states.append, DATA_QOS)
        for n in nodes:
            ex.add_node(n)
        assert spin_until(ex, lambda: nodes[3].finished, timeout_s=60.0)
        assert spin_until(ex, lambda: len(states) == round(duration_s * 1000))
        for n in nodes:
            n.destroy_node()
    positions = np.array([m.position for m in states])
    assert [list(m.name) for m in states[:1]] == [['gantry_x', 'gantry_y', 'rod_1', 'rod_2',
                                                   'rod_3']]
    np.testing.assert_array_equal(positions[:, :2], 0.0)  # head_only: the gantry clamped
    return positions[:, 2:]


#: Computed-torque rod gains for the in-process realtime loops at 100-200 Hz: the defaults
#: are chosen at 1 kHz, and at 100 Hz their sampled loop has no margin left once a command
#: comes a period late, which a starved in-process loop on a loaded machine makes happen
#: (the plant diverged in 0.3 s); these keep a gain margin of 3 with a period late at
#: 100 Hz (core.gain_margin).
SLOW_LOOP_GAINS = [Parameter('controller.computed_torque.kp', value=[400.0] * 3),
                   Parameter('controller.computed_torque.kd', value=[30.0] * 3)]


@pytest.mark.graph
def test_a_realtime_controller_warns_of_gains_a_late_command_makes_unstable(
        capfd: pytest.CaptureFixture[str]) -> None:
    """Realtime at 100 Hz with the 1 kHz defaults: the computed-torque loop keeps its
    margin 2 / (Kd dt) as set but has none with a command a period late, and the
    controller says so at its start; at 1 kHz, or with gains for 100 Hz, it does not."""
    from engraver_ros.core import DEFAULT_GAINS, home_rod_mass, late_gain_margins

    kp, kd = DEFAULT_GAINS['computed_torque']
    margin, late = late_gain_margins('computed_torque', [kp] * 3, [kd] * 3, 100.0,
                                     home_rod_mass(MACHINE))
    assert margin == pytest.approx(2.0 / (kd * 0.01), rel=1e-8) and late == 0.0
    with ros_context() as (ctx, _):
        for rate, gains, warned in ((100.0, [], True), (1000.0, [], False),
                                    (100.0, SLOW_LOOP_GAINS, False)):
            node = Controller(context=ctx, parameter_overrides=[
                *MACHINE_FILE, Parameter('mode', value='realtime'),
                Parameter('rate_hz', value=rate), *gains])
            node.destroy_node()
            err = capfd.readouterr().err
            assert ('unstable with a command one period late' in err) == warned, (rate, err)


def realtime_nodes(ctx, rate: float, duration: float, *plant: Parameter) -> tuple:
    """The trajectory, IK, controller and plant in realtime mode at ``rate`` [Hz] for
    ``duration`` [s]; ``plant``: more plant parameters."""
    overrides = [*MACHINE_FILE, Parameter('mode', value='realtime'),
                 Parameter('rate_hz', value=rate), Parameter('scenario.duration_s', value=duration)]
    return (TrajectoryGenerator(context=ctx, parameter_overrides=[
                *overrides, Parameter('lead_steps', value=20)]),
            InverseKinematics(context=ctx, parameter_overrides=overrides),
            Controller(context=ctx, parameter_overrides=[*overrides, *SLOW_LOOP_GAINS]),
            PlantSimulator(context=ctx, parameter_overrides=[
                *overrides, Parameter('start_delay_s', value=0.0),
                Parameter('wait_for_reference', value=True), *plant]))


@pytest.mark.graph
@pytest.mark.realtime
@pytest.mark.alone
def test_realtime_graph_in_process_steps_on_the_wall_clock() -> None:
    """Realtime: the plant ticks on its own wall schedule, never faster than real time."""
    rate, duration = 200.0, 0.5
    with ros_context() as (ctx, ex):
        traj, ik, ctrl, plant = realtime_nodes(ctx, rate, duration)
        nodes = [traj, ik, ctrl, plant]
        for n in nodes:
            ex.add_node(n)
        assert spin_until(ex, lambda: plant.running, timeout_s=10.0)
        t0 = time.monotonic()
        assert spin_until(ex, lambda: plant.finished, timeout_s=20.0)
        wall = time.monotonic() - t0
        steps = round(rate * duration)
        assert plant.plant.steps == steps
        assert wall >= (steps - 1) / rate  # one tick per period at most
        assert traj.wall_origin is not None  # references followed the wall clock
        summary = plant.stats.summary()
        assert summary['periods'] >= steps - 1
        assert 0 <= summary['skipped_periods'] <= summary['missed_periods'] \
            <= summary['periods']
        assert 0.0 <= summary['latency_p50_ms'] <= summary['latency_p99_ms']
        assert ctrl.diagnostics.counters.get('commands', 0) > 0
        for n in nodes:
            n.destroy_node()


@pytest.mark.graph
def test_graph_in_process_equals_core_loop_bit_for_bit() -> None:
    """The nodes compute exactly what the core loop computes: same floats, step by step."""
    duration = 0.25
    overrides = [Parameter('scenario.duration_s', value=duration),
                 Parameter('scenario.disturbance.type', value='uniform_random'),
                 Parameter('scenario.disturbance.seed', value=3)]
    positions = run_graph_in_process(duration, overrides)
    law = ControllerConfig().make_law(MACHINE)
    core = simulate(MACHINE, law, Circle(), duration,
                    disturbance=UniformRandom(0.0, 1000.0, seed=3))
    np.testing.assert_array_equal(positions, core.rod_lengths)


@pytest.mark.graph
@pytest.mark.parametrize(('overrides', 'match'), [
    ([Parameter('controller.law', value='lqr')], 'controller.law'),
    ([Parameter('rate_hz', value=0.5)], 'rate_hz'),
    ([Parameter('machine.r2_m', value=0.5)], 'r2_m'),
    ([Parameter('controller.pd.kp', value=[1.0, -1.0, 1.0])], 'controller.pd.kp'),
])
def test_bad_parameters_refuse_to_start(overrides: list[Parameter], match: str) -> None:
    with ros_context() as (ctx, _), pytest.raises((ParameterException, ValueError), match=match):
        Controller(context=ctx, parameter_overrides=[*MACHINE_FILE, *overrides])


@pytest.mark.graph
def test_bad_params_file_exits_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    rate_hz: 1000\n')  # integer, not double
    out = subprocess.run([sys.executable, '-m', 'engraver_ros.nodes.controller', '--ros-args',
                          '--params-file', str(bad)], capture_output=True, text=True,
                         timeout=60, env=isolated_env(unique_domain()), cwd=REPO)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert 'parameter rate_hz' in lines[0] and str(bad) in lines[0]


@pytest.mark.graph
def test_run_time_switch_appears_in_the_bag_at_its_step(tmp_path: Path) -> None:
    from engraver_ros.bag import read_messages
    from engraver_ros.nodes.bag_recorder import BagRecorder

    duration = 0.4
    overrides = [Parameter('scenario.duration_s', value=duration)]
    with ros_context() as (ctx, ex):
        recorder = BagRecorder(context=ctx, parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path)), Parameter('bag_name', value='switch'),
            Parameter('run.law', value='computed_torque')])
        nodes = [TrajectoryGenerator(context=ctx, parameter_overrides=[*MACHINE_FILE, *overrides]),
                 InverseKinematics(context=ctx, parameter_overrides=MACHINE_FILE),
                 Controller(context=ctx, parameter_overrides=MACHINE_FILE),
                 PlantSimulator(context=ctx, parameter_overrides=[
                     *MACHINE_FILE, *overrides, Parameter('wait_for_subscribers', value=2),
                     Parameter('start_delay_s', value=0.2)])]
        for n in [recorder, *nodes]:
            ex.add_node(n)
        controller, plant = nodes[2], nodes[3]
        assert spin_until(ex, lambda: plant.plant.steps >= 200, timeout_s=60.0)
        assert controller.set_parameters_atomically(
            [Parameter('controller.law', value='pd')]).successful
        assert spin_until(ex, lambda: plant.finished, timeout_s=60.0)
        assert spin_until(ex, lambda: recorder.counts.get('/rod_forces/command', 0) == 400)
        recorder.close()
        for n in [recorder, *nodes]:
            n.destroy_node()
    bag = tmp_path / 'switch'
    statuses = [s for _, m in read_messages(bag, '/diagnostics') for s in m.status
                if s.hardware_id == 'controller'
                and any(kv.key == 'law' and kv.value == 'pd' for kv in s.values)]
    assert statuses, 'the switch is not in the bag'
    step = int(next(kv.value for kv in statuses[0].values if kv.key == 'law_since_step'))
    assert 200 <= step < 400
    events = [e for _, e in read_messages(bag, '/parameter_events')
              if any(p.name == 'controller.law' for p in e.changed_parameters)]
    assert events and events[0].node == '/controller'
    # the command at that step is PD's, the one before is computed torque's
    refs = {stamp_ns(m.header.stamp): m.points[0] for _, m in read_messages(bag, 'joint_reference')}
    states = {stamp_ns(m.header.stamp): m for _, m in read_messages(bag, 'joint_states')}
    commands = {stamp_ns(m.header.stamp): m.effort for _, m in read_messages(
        bag, 'rod_forces/command')}
    for k, law in ((step - 1, 'computed_torque'), (step, 'pd')):
        stamp = step_stamp(k, 1000.0)
        p, s = refs[stamp], states[stamp]
        ref = RodReference.of(p.positions[2:], p.velocities[2:], p.accelerations[2:])
        expected = ControllerConfig(law=law).make_law(MACHINE).command(
            ref, RodState.of(s.position[2:], s.velocity[2:]))
        np.testing.assert_allclose(commands[stamp], five(expected), rtol=1e-9, atol=1e-9)


def test_serve_deadline_runs_a_due_schedule_once_and_returns_the_wait() -> None:
    class Scheduled:
        def __init__(self, deadline: float | None) -> None:
            self.deadline, self.calls = deadline, 0

        def on_deadline(self) -> None:
            self.calls += 1
            self.deadline = time.monotonic() + 0.2

    idle = Scheduled(None)
    assert serve_deadline(idle, idle_s=0.5) == 0.5 and idle.calls == 0  # type: ignore[arg-type]
    due = Scheduled(time.monotonic() - 0.01)
    wait = serve_deadline(due, idle_s=0.5)  # type: ignore[arg-type]
    assert due.calls == 1 and 0.1 < wait <= 0.2
    later = Scheduled(time.monotonic() + 0.05)
    assert 0.0 < serve_deadline(later, idle_s=0.01) <= 0.01  # type: ignore[arg-type]
    assert later.calls == 0


@pytest.mark.graph
@pytest.mark.realtime
@pytest.mark.alone
def test_realtime_brake_holds_the_rods_and_a_new_controller_releases_it() -> None:
    """Realtime: commands stop (the controller is gone) -> after command_timeout_s the rods
    are held at their lengths, at rest, with no actuator force, and ERROR is reported; a
    controller started again releases the brake from rest at the held pose."""
    # a command timeout long against a starved in-process loop's gaps (a loaded machine)
    rate, duration, timeout = 100.0, 30.0, 1.0
    with ros_context() as (ctx, ex):
        traj, ik, ctrl, plant = realtime_nodes(ctx, rate, duration,
                                               Parameter('command_timeout_s', value=timeout))
        tap = Node('tap', context=ctx)
        states: list[JointState] = []
        tap.create_subscription(JointState, 'joint_states', states.append, DATA_QOS)
        for n in (traj, ik, ctrl, plant, tap):
            ex.add_node(n)
        # the loop commanded (under load the plant may step braked before the first
        # command: a starved start)
        assert spin_until(ex, lambda: plant.plant.steps >= 100 and plant.latest is not None
                          and not plant.braking, timeout_s=20.0)
        ex.remove_node(ctrl)
        ctrl.destroy_node()
        # the brake that holds is the one after the last command ever taken: under load the
        # plant may already be braking (a starved start) and a command the controller left
        # queued releases it once more, so wait until no command has come for two timeouts
        assert spin_until(ex, lambda: plant.braking and plant.latest is not None
                          and time.monotonic() - plant.latest[2] > 2 * timeout, timeout_s=15.0)
        assert plant.diagnostics.level == 'ERROR' and 'braked' in plant.diagnostics.message
        # the states after the brake came on (some published before may still be queued)
        first = step_stamp(plant.plant.steps + 1, rate)

        def braked() -> list[JointState]:
            return [m for m in states if stamp_ns(m.header.stamp) >= first][:40]

        assert spin_until(ex, lambda: len(braked()) >= 40, timeout_s=20.0)
        held = braked()
        for msg in held:  # lengths locked, at rest, the brake carries the load
            np.testing.assert_array_equal(msg.position, held[0].position)
            assert list(msg.velocity) == [0.0] * 5
            assert list(msg.effort) == [0.0] * 5
        assert plant.diagnostics.counters['braked_steps'] >= 40
        assert not plant.finished  # sim time runs on in realtime; the run goes on
        again = Controller(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('mode', value='realtime'), Parameter('rate_hz', value=rate),
            *SLOW_LOOP_GAINS])
        ex.add_node(again)
        started = time.monotonic()
        assert spin_until(ex, lambda: not plant.braking, timeout_s=15.0), (
            again.diagnostics.level, again.diagnostics.message, again.diagnostics.counters,
            plant.diagnostics.message, plant.diagnostics.counters)
        released_after = time.monotonic() - started
        assert plant.diagnostics.level == 'OK' and 'brake released' in plant.diagnostics.message
        steps = plant.plant.steps
        assert spin_until(ex, lambda: plant.plant.steps >= steps + 20, timeout_s=20.0)
        assert not plant.braking
        released = step_stamp(steps + 1, rate)
        assert spin_until(ex, lambda: any(  # commanded again (the tap may lag the plant)
            stamp_ns(m.header.stamp) >= released and any(e != 0.0 for e in m.effort)
            for m in states), timeout_s=20.0)
        print(f'brake released {released_after:.3f} s after the new controller was up')
        for n in (traj, ik, again, plant, tap):
            n.destroy_node()


@pytest.mark.graph
def test_plant_takes_a_push_only_within_its_window_and_limit() -> None:
    from geometry_msgs.msg import WrenchStamped

    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *MACHINE_FILE, Parameter('start_delay_s', value=0.0),
            Parameter('wait_for_subscribers', value=0)])
        tap = Node('tap', context=ctx)
        applied: list[WrenchStamped] = []
        tap.create_subscription(WrenchStamped, 'disturbance/applied', applied.append, DATA_QOS)
        cmd = tap.create_publisher(JointState, 'rod_forces/command', DATA_QOS)
        push = tap.create_publisher(WrenchStamped, 'disturbance/wrench', 10)
        ex.add_node(plant)
        ex.add_node(tap)
        assert spin_until(ex, lambda: len(applied) == 1 and push.get_subscription_count() > 0)

        def wrench(force_y: float, stamp_s: float) -> WrenchStamped:
            msg = WrenchStamped()
            msg.header.frame_id = 'tool_tip'
            msg.header.stamp = joint_state(round(stamp_s * 1e9)).header.stamp
            msg.wrench.force.y = force_y
            return msg

        push.publish(wrench(800.0, 1000.0))                                  # far future
        push.publish(wrench(MACHINE.external_force_max_n * 1.01, 0.0))      # too large
        counters = plant.diagnostics.counters
        assert spin_until(ex, lambda: counters.get('dropped_bad_wrench_out_of_window') == 1
                          and counters.get('dropped_bad_wrench_too_large') == 1)
        push.publish(wrench(800.0, 0.0))                                     # unstamped: taken
        assert spin_until(ex, lambda: counters['external_wrenches'] == 1)
        for k in range(3):
            cmd.publish(joint_state(step_stamp(k, 1000.0), efforts=five([0.0] * 3)))
            assert spin_until(ex, lambda n=k: len(applied) == n + 2)
        # from the next step on, for external_wrench_hold_s
        assert [m.wrench.force.y for m in applied] == [0.0, 800.0, 800.0, 800.0]
        plant.destroy_node()
        tap.destroy_node()

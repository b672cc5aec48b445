"""Sensor channels (bias, noise, quantization, decimation) and the sensor node in-process."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Transform, Twist, Vector3Stamped, WrenchStamped
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosutil import machine_overrides, ros_context, spin_until, unique_domain
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from engraver_ros.contract import JOINT_NAMES, ROD_NAMES, stamp_ns, step_of, step_stamp
from engraver_ros.core.sensors import SensorChannel, decimation
from engraver_ros.nodes import sensor_node
from engraver_ros.nodes.qos import DATA_QOS, REFERENCE_QOS
from engraver_ros.nodes.sensor_node import (
    DISPLACEMENT_STREAMS,
    ENCODER_STREAMS,
    FORCE_STREAMS,
    SensorNode,
)
from engraver_ros.nodes.stamps import to_time

# -- SensorChannel ---------------------------------------------------------------------------


def test_ideal_channel_returns_the_value_exactly() -> None:
    ch = SensorChannel()
    values = np.array([0.0, -180.97, 92.77, 1e-12, 3.0e5])
    np.testing.assert_array_equal(ch.measure(values), values)
    assert ch.measure(0.125).shape == ()
    assert ch.read(-180.97) == -180.97
    assert ch.ideal


def test_bias_adds_exactly() -> None:
    ch = SensorChannel(bias=0.5)
    np.testing.assert_array_equal(ch.measure([1.0, -2.0, 0.25]), [1.5, -1.5, 0.75])
    assert ch.read(-0.5) == 0.0


@pytest.mark.parametrize(('value', 'resolution', 'expected'), [
    (0.3, 0.5, 0.5),        # nearer 0.5 than 0
    (0.2, 0.5, 0.0),
    (-0.3, 0.5, -0.5),
    (0.25, 0.5, 0.5),       # a tie rounds up (towards +inf)
    (-0.25, 0.5, 0.0),
    (1.26, 0.25, 1.25),
    (-180.97, 1.0, -181.0),
    (92.77, 0.5, 93.0),
])
def test_resolution_quantizes(value: float, resolution: float, expected: float) -> None:
    ch = SensorChannel(resolution=resolution)
    assert float(ch.measure(value)) == expected
    assert ch.read(value) == expected


def test_quantization_applies_after_bias_to_multiples_of_the_step() -> None:
    ch = SensorChannel(bias=0.375, resolution=0.25)   # binary fractions: exact arithmetic
    np.testing.assert_array_equal(ch.measure([0.0, 0.5, -1.0]), [0.5, 1.0, -0.5])
    mm = SensorChannel(resolution=1e-5)                # a 0.01 mm displacement sensor
    out = mm.measure(np.linspace(-7e-4, 4e-4, 23))
    np.testing.assert_allclose(out / 1e-5, np.round(out / 1e-5), atol=1e-9)
    assert np.abs(out - np.linspace(-7e-4, 4e-4, 23)).max() <= 0.5e-5 + 1e-15


def test_noise_statistics() -> None:
    n, std, bias = 20000, 2.0, -3.0
    out = SensorChannel(noise_std=std, bias=bias, seed=7, stream=1).measure(np.zeros(n))
    assert out.shape == (n,)
    # Mean: standard error std/sqrt(n); std: standard error about std/sqrt(2n).
    assert abs(out.mean() - bias) < 4.0 * std / math.sqrt(n)
    assert abs(out.std(ddof=1) - std) < 4.0 * std / math.sqrt(2 * n)


def test_noise_is_reproducible_per_seed_and_stream() -> None:
    def readings(seed: int, stream: int) -> np.ndarray:
        return SensorChannel(noise_std=1.0, seed=seed, stream=stream).measure(np.zeros(50))

    np.testing.assert_array_equal(readings(3, 0), readings(3, 0))
    assert not np.array_equal(readings(3, 0), readings(4, 0))
    assert not np.array_equal(readings(3, 0), readings(3, 1))
    ch = SensorChannel(noise_std=1.0, seed=3)
    first = ch.measure(np.zeros(50))
    ch.reset()
    np.testing.assert_array_equal(ch.measure(np.zeros(50)), first)


def test_read_draws_the_same_sequence_as_measure() -> None:
    a = SensorChannel(noise_std=0.3, bias=0.1, resolution=0.01, seed=5, stream=2)
    b = SensorChannel(noise_std=0.3, bias=0.1, resolution=0.01, seed=5, stream=2)
    values = [0.0, 1.5, -2.0, 7.25]
    assert [a.read(v) for v in values] == [float(b.measure(v)) for v in values]


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'noise_std': -0.1}, 'noise_std'),
    ({'noise_std': math.nan}, 'noise_std'),
    ({'resolution': -1.0}, 'resolution'),
    ({'bias': math.inf}, 'bias'),
    ({'bias': 'x'}, 'bias'),
    ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'),
    ({'seed': True}, 'seed'),
    ({'stream': -2}, 'stream'),
])
def test_channel_arguments_are_checked(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        SensorChannel(**kwargs)


def test_measure_rejects_non_numeric() -> None:
    with pytest.raises(ValueError, match='value'):
        SensorChannel().measure('abc')


def test_decimation() -> None:
    assert decimation(1000.0, 1000.0) == 1
    assert decimation(1000.0, 100.0) == 10
    assert decimation(1000, 250) == 4
    assert decimation(3.0, 1.0) == 3
    assert decimation(1000.0, 1000.0 / 3.0) == 3     # within round-off of an integer
    with pytest.raises(ValueError, match='sensor_rate_hz .* must not exceed plant_rate_hz'):
        decimation(1000.0, 2000.0)
    with pytest.raises(ValueError, match='must divide plant_rate_hz'):
        decimation(1000.0, 300.0)
    with pytest.raises(ValueError, match='must divide plant_rate_hz'):
        decimation(1000.0, 999.0)
    with pytest.raises(ValueError, match='sensor_rate_hz'):
        decimation(1000.0, 0.0)
    with pytest.raises(ValueError, match='plant_rate_hz'):
        decimation(math.nan, 100.0)


# -- the node --------------------------------------------------------------------------------

RATE = 1000.0
EFFORTS = np.array([-180.97, 92.77, 1234.5])


@dataclass
class Harness:
    executor: SingleThreadedExecutor
    node: SensorNode
    test: Node
    joints: Any
    state: Any
    reference: Any
    wrenches: dict[str, list[WrenchStamped]] = field(default_factory=dict)
    displacements: list[Vector3Stamped] = field(default_factory=list)
    encoders: list[JointState] = field(default_factory=list)
    diagnostics: list[DiagnosticArray] = field(default_factory=list)

    def spin_until(self, condition: Any, timeout_s: float = 5.0) -> None:
        assert spin_until(self.executor, condition, timeout_s)

    def settle(self, seconds: float = 0.05) -> None:
        """Spin for ``seconds`` more, so that anything still in flight arrives."""
        spin_until(self.executor, lambda: False, seconds)

    def send_joints(self, k: int, efforts: Sequence[float],
                    names: Sequence[str] | None = None,
                    positions: Sequence[float] | None = None,
                    gantry: Sequence[float] = (0.0, 0.0)) -> None:
        """joint_states of step k: the rods' ``efforts`` [N] and ``positions`` (default
        0.5 m each), the gantry at ``gantry`` [m] with no effort; with ``names`` the
        values go as given (a malformed message)."""
        msg = JointState()
        msg.header.stamp = to_time(step_stamp(k, RATE))
        rods = [0.5] * len(efforts) if positions is None else list(positions)
        if names is None:
            msg.name = list(JOINT_NAMES)
            msg.position = [float(gantry[0]), float(gantry[1]), *rods]
            msg.effort = [0.0, 0.0, *(float(e) for e in efforts)]
        else:
            msg.name = list(names)
            msg.position = rods
            msg.effort = [float(e) for e in efforts]
        msg.velocity = [0.0] * len(msg.effort)
        self.joints.publish(msg)

    def send_state(self, k: int, point: Sequence[float]) -> None:
        msg = PoseStamped()
        msg.header.stamp = to_time(step_stamp(k, RATE))
        msg.header.frame_id = 'world'
        p = msg.pose.position
        p.x, p.y, p.z = (float(v) for v in point)
        msg.pose.orientation.w = 1.0
        self.state.publish(msg)

    def send_reference(self, k: int, point: Sequence[float]) -> None:
        msg = MultiDOFJointTrajectory()
        msg.header.stamp = to_time(step_stamp(k, RATE))
        msg.header.frame_id = 'world'
        msg.joint_names = ['tool_tip']
        transform = Transform()
        transform.translation.x, transform.translation.y, transform.translation.z = (
            float(v) for v in point)
        transform.rotation.w = 1.0
        msg.points = [MultiDOFJointTrajectoryPoint(transforms=[transform],
                                                   velocities=[Twist()],
                                                   accelerations=[Twist()])]
        self.reference.publish(msg)

    def steps(self, topic: str) -> list[int]:
        msgs: Sequence[Any] = (self.displacements if topic == 'displacement'
                               else self.wrenches[topic])
        return [step_of(stamp_ns(m.header.stamp), RATE) for m in msgs]


@contextmanager
def harness(**params: Any) -> Iterator[Harness]:
    """The sensor node with ``params`` and a test node wired to all its topics."""
    overrides = [Parameter(name.replace('__', '.'), value=value) for name, value in
                 {'rate_hz': RATE, **params}.items()]
    overrides = [*machine_overrides(), *overrides]
    with ros_context() as (context, executor):
        node = SensorNode(context=context, parameter_overrides=overrides)
        test = Node('sensor_test', context=context)
        h = Harness(executor, node, test,
                    test.create_publisher(JointState, 'joint_states', DATA_QOS),
                    test.create_publisher(PoseStamped, 'tip/state', DATA_QOS),
                    test.create_publisher(MultiDOFJointTrajectory, 'tip/reference',
                                          REFERENCE_QOS))
        subs = []
        for name in ROD_NAMES:
            h.wrenches[name] = []
            subs.append(test.create_subscription(
                WrenchStamped, f'sensors/{name}/wrench', h.wrenches[name].append,
                DATA_QOS))
        subs.append(test.create_subscription(Vector3Stamped, 'sensors/tip_displacement',
                                             h.displacements.append, DATA_QOS))
        subs.append(test.create_subscription(JointState, 'sensors/gantry_encoders',
                                             h.encoders.append, DATA_QOS))
        subs.append(test.create_subscription(DiagnosticArray, '/diagnostics',
                                             h.diagnostics.append, 10))
        executor.add_node(node)
        executor.add_node(test)
        try:
            h.spin_until(lambda: all(p.get_subscription_count() >= 1
                                     for p in (h.joints, h.state, h.reference))
                         and all(s.get_publisher_count() >= 1 for s in subs))
            yield h
        finally:
            executor.remove_node(test)
            executor.remove_node(node)
            test.destroy_node()
            node.destroy_node()


def tip(k: int) -> tuple[float, float, float]:
    return (0.1 * math.sin(0.01 * k), 0.1 * math.cos(0.01 * k), -0.5 + 1e-4 * k)


def ref(k: int) -> tuple[float, float, float]:
    return (0.1 * math.sin(0.0101 * k), 0.1 * math.cos(0.0099 * k), -0.5)


@pytest.mark.graph
def test_ideal_sensors_reproduce_effort_and_deviation_exactly() -> None:
    n = 8
    with harness() as h:
        for k in range(n + 3):                 # references run ahead of the plant
            h.send_reference(k, ref(k))
        for k in range(n):
            h.send_joints(k, EFFORTS * (k + 1), gantry=(0.01 * k, -0.002 * k))
            h.send_state(k, tip(k))
        h.spin_until(lambda: len(h.displacements) == n and len(h.encoders) == n
                     and all(len(w) == n for w in h.wrenches.values()))
        for k, m in enumerate(h.encoders):  # ideal encoders read the gantry exactly
            assert step_of(stamp_ns(m.header.stamp), RATE) == k
            assert list(m.name) == ['gantry_x', 'gantry_y']
            assert list(m.position) == [0.01 * k, -0.002 * k]
        for i, name in enumerate(ROD_NAMES):
            msgs = h.wrenches[name]
            assert h.steps(name) == list(range(n))
            for k, m in enumerate(msgs):
                assert m.header.frame_id == name
                assert m.wrench.force.z == EFFORTS[i] * (k + 1)
                assert (m.wrench.force.x, m.wrench.force.y) == (0.0, 0.0)
                t = m.wrench.torque
                assert (t.x, t.y, t.z) == (0.0, 0.0, 0.0)
        assert h.steps('displacement') == list(range(n))
        for k, m in enumerate(h.displacements):
            assert m.header.frame_id == 'world'
            expected = tuple(a - b for a, b in zip(tip(k), ref(k), strict=True))
            assert (m.vector.x, m.vector.y, m.vector.z) == expected
        counters = h.node.diagnostics.counters
        assert counters['published_wrenches'] == 3 * n
        assert counters['published_displacements'] == n
        assert counters['published_encoders'] == n
        assert counters['missing_reference'] == 0
        assert not [k for k in counters if k.startswith('dropped_')]
        h.node.diagnostics.publish()
        h.spin_until(lambda: any(s.hardware_id == 'sensor_node'
                                 for a in h.diagnostics for s in a.status))
        h.settle()
        status = [s for a in h.diagnostics for s in a.status
                  if s.hardware_id == 'sensor_node'][-1]  # the timer may have sent older ones
        values = {kv.key: kv.value for kv in status.values}
        assert values['published_wrenches'] == str(3 * n)
        assert values['published_displacements'] == str(n)
        assert values['decimation'] == '1'


@pytest.mark.graph
def test_decimation_outputs_every_tenth_sample() -> None:
    with harness(sensors__rate_hz=100.0) as h:
        last = 30
        for k in range(last + 1):
            h.send_reference(k, ref(k))
        for k in range(last + 1):
            h.send_joints(k, EFFORTS)
            h.send_state(k, tip(k))
        h.spin_until(lambda: len(h.displacements) == 4
                     and all(len(w) == 4 for w in h.wrenches.values()))
        h.settle()                              # nothing else arrives
        for name in ROD_NAMES:
            assert h.steps(name) == [0, 10, 20, 30]
        assert h.steps('displacement') == [0, 10, 20, 30]
        assert h.node.decimation == 10


@pytest.mark.graph
def test_a_missing_reference_is_counted_and_a_late_one_still_matches() -> None:
    with harness() as h:
        h.send_reference(0, ref(0))
        h.send_state(0, tip(0))
        h.spin_until(lambda: len(h.displacements) == 1)
        h.send_state(1, tip(1))                  # its reference never comes
        h.send_state(2, tip(2))                  # its reference comes after it: it waits
        h.settle()
        assert h.node.diagnostics.counters['missing_reference'] == 0
        assert len(h.displacements) == 1
        h.send_reference(2, ref(2))              # step 1 is skipped: counted missing
        h.spin_until(lambda: len(h.displacements) == 2)
        h.send_reference(3, ref(3))
        h.send_state(3, tip(3))
        h.spin_until(lambda: len(h.displacements) == 3)
        assert h.steps('displacement') == [0, 2, 3]
        m = h.displacements[1]
        assert (m.vector.x, m.vector.y, m.vector.z) == tuple(
            a - b for a, b in zip(tip(2), ref(2), strict=True))
        assert h.node.diagnostics.counters['missing_reference'] == 1
        assert h.node.diagnostics.level == 'WARN'


@pytest.mark.graph
def test_head_only_joint_states_are_read_by_name_with_the_gantry_absent() -> None:
    """head_only: the rods alone, in any order, are a whole state (the gantry reads 0);
    with a gantry joint among them, likewise."""
    with harness() as h:
        h.send_joints(0, [3.0, 1.0, 2.0], names=['rod_3', 'rod_1', 'rod_2'])
        h.send_joints(1, [0.0, 2.0, 1.0, 3.0], names=['gantry_y', 'rod_2', 'rod_1', 'rod_3'])
        h.spin_until(lambda: all(len(w) == 2 for w in h.wrenches.values()))
        for k in (0, 1):
            forces = [h.wrenches[n][k].wrench.force.z for n in ROD_NAMES]
            assert forces == [1.0, 2.0, 3.0]  # by name, whatever the order
        assert not any(k.startswith('dropped_') and v for k, v in
                       h.node.diagnostics.counters.items())


@pytest.mark.graph
@pytest.mark.parametrize(('bad', 'reason'), [
    ({'efforts': [1.0, math.nan, 2.0]}, 'dropped_bad_joint_states_non_finite'),
    ({'efforts': [1.0, math.inf, 2.0]}, 'dropped_bad_joint_states_non_finite'),
    ({'efforts': [1.0, 2.0], 'names': ['rod_1', 'rod_2']},
     'dropped_bad_joint_states_missing_joint'),
    ({'efforts': [1.0, 2.0, 3.0], 'names': ['rod_1', 'rod_2', 'rod_9']},
     'dropped_bad_joint_states_unknown_joint'),
    ({'efforts': [1.0, 2.0, 3.0, 4.0], 'names': ['rod_1', 'rod_2', 'rod_3', 'rod_1']},
     'dropped_bad_joint_states_repeated_joint'),
    ({'efforts': [1.0, 2.0, 3.0], 'names': ['rod_1', 'rod_2', 'rod_3', 'gantry_x']},
     'dropped_bad_joint_states_length_mismatch'),
    # a NaN position, though the sensors measure only the efforts
    ({'efforts': [1.0, 2.0, 3.0], 'positions': [0.5, math.nan, 0.5]},
     'dropped_bad_joint_states_non_finite'),
])
def test_bad_joint_states_are_dropped(bad: dict[str, Any], reason: str) -> None:
    with harness() as h:
        h.send_joints(0, EFFORTS)
        h.send_joints(1, **bad)
        h.send_joints(1, EFFORTS)                # k = 1 again, now valid: still accepted
        h.send_joints(1, EFFORTS * 2)            # not newer than the last used: dropped
        h.send_joints(2, EFFORTS)
        h.spin_until(lambda: all(len(w) == 3 for w in h.wrenches.values()))
        h.settle()
        for name in ROD_NAMES:
            assert h.steps(name) == [0, 1, 2]
        assert h.wrenches['rod_1'][1].wrench.force.z == EFFORTS[0]
        counters = h.node.diagnostics.counters
        assert counters[reason] == 1
        assert counters['dropped_bad_joint_states_old_stamp'] == 1
        assert counters['published_wrenches'] == 9


@pytest.mark.graph
def test_bad_tip_state_and_reference_are_dropped() -> None:
    with harness() as h:
        h.send_reference(0, (math.nan, 0.0, -0.5))
        h.send_reference(0, ref(0))
        h.send_reference(1, ref(1))
        h.send_state(0, (0.0, math.inf, -0.5))
        h.send_state(0, tip(0))
        h.send_state(0, tip(0))                  # a repeated stamp
        h.send_state(1, tip(1))
        h.spin_until(lambda: len(h.displacements) == 2)
        assert h.steps('displacement') == [0, 1]
        counters = h.node.diagnostics.counters
        assert counters['dropped_bad_tip_reference'] == 1
        assert counters['dropped_bad_tip_state'] == 1
        assert counters['dropped_bad_tip_state_old_stamp'] == 1


@pytest.mark.graph
def test_noisy_sensors_are_reproducible_channels() -> None:
    """The node's readings are those of SensorChannel(seed, stream) for each rod and axis."""
    params = {'sensors__seed': 11, 'sensors__force__noise_std_n': 5.0,
              'sensors__force__bias_n': -2.0, 'sensors__force__resolution_n': 0.5,
              'sensors__displacement__noise_std_m': 2e-5,
              'sensors__displacement__resolution_m': 1e-5,
              'sensors__encoder__noise_std_m': 1e-6, 'sensors__encoder__bias_m': 3e-6,
              'sensors__encoder__resolution_m': 1e-6}
    n = 5
    gantry = (0.1234567, -0.0456789)
    with harness(**params) as h:
        for k in range(n):
            h.send_reference(k, ref(k))
        for k in range(n):
            h.send_joints(k, EFFORTS, gantry=gantry)
            h.send_state(k, tip(k))
        h.spin_until(lambda: len(h.displacements) == n and len(h.encoders) == n
                     and all(len(w) == n for w in h.wrenches.values()))
        for j, stream in enumerate(ENCODER_STREAMS):
            ch = SensorChannel(1e-6, 3e-6, 1e-6, 11, stream)
            assert [m.position[j] for m in h.encoders] == [ch.read(gantry[j]) for _ in range(n)]
        for name, stream in zip(ROD_NAMES, FORCE_STREAMS, strict=True):
            ch = SensorChannel(5.0, -2.0, 0.5, 11, stream)
            i = ROD_NAMES.index(name)
            assert [m.wrench.force.z for m in h.wrenches[name]] == [
                ch.read(EFFORTS[i]) for _ in range(n)]
        for axis, stream in zip('xyz', DISPLACEMENT_STREAMS, strict=True):
            ch = SensorChannel(2e-5, 0.0, 1e-5, 11, stream)
            j = 'xyz'.index(axis)
            assert [getattr(m.vector, axis) for m in h.displacements] == [
                ch.read(tip(k)[j] - ref(k)[j]) for k in range(n)]


@pytest.mark.graph
@pytest.mark.parametrize(('params', 'name'), [
    ({'sensors.rate_hz': 300.0}, 'sensors.rate_hz'),
    ({'sensors.rate_hz': 2000.0}, 'sensors.rate_hz'),
    ({'rate_hz': 500.0, 'sensors.rate_hz': 1000.0}, 'sensors.rate_hz'),
    ({'sensors.force.noise_std_n': -1.0}, 'sensors.force.noise_std_n'),
    ({'sensors.displacement.resolution_m': -1e-5}, 'sensors.displacement.resolution_m'),
    ({'sensors.seed': -3}, 'sensors.seed'),
    ({'sensors.force.bias_n': math.inf}, 'sensors.force.bias_n'),
])
def test_bad_parameters_raise_at_construction(params: dict[str, Any], name: str) -> None:
    with ros_context() as (context, _):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        with pytest.raises(ParameterException, match=name.replace('.', r'\.')):
            SensorNode(context=context, parameter_overrides=overrides)


@pytest.mark.graph
def test_main_exits_2_on_a_bad_parameter(monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', str(unique_domain()))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    code = sensor_node.main(['sensor_node', '--ros-args', '-p', 'sensors.rate_hz:=300.0'])
    assert code == 2
    assert 'parameter sensors.rate_hz' in capsys.readouterr().err

"""The 5-DOF machine through the node graph: head_only as before, tcp bit for bit the core."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosutil import (
    bag_messages,
    isolated_env,
    machine_overrides,
    ros_context,
    spin_until,
    tap_plant,
    unique_domain,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from engraver_ros.analysis.series import load_run
from engraver_ros.contract import stamp_ns, step_stamp
from engraver_ros.core import TipSample, load_controller_config, load_machine_params
from engraver_ros.core.machine_kinematics import (
    MachineKinematics,
    tilts_of_quaternion,
    tool_quaternion,
)
from engraver_ros.core.machine_simulate import simulate_machine, tool_axis_angle
from engraver_ros.core.scenario import load_scenario
from engraver_ros.nc.run import load_program_run
from engraver_ros.nodes.controller import Controller
from engraver_ros.nodes.inverse_kinematics import InverseKinematics
from engraver_ros.nodes.messages import joint_reference_msg, joint_state, tip_reference_msg
from engraver_ros.nodes.plant_simulator import PlantSimulator
from engraver_ros.nodes.qos import DATA_QOS, LOCKSTEP_QOS, REFERENCE_QOS
from engraver_ros.nodes.sensor_node import SensorNode
from engraver_ros.paths import config_file

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / 'data'
RATE_HZ = 1000.0
MACHINE = load_machine_params(config_file('machine.yaml'))
TCP = dataclasses.replace(MACHINE, kinematics='tcp')

#: A short 5-axis program: the tool tilts about X and Y while the tip moves, so the gantry
#: must carry the tip's lateral offset; about 1.6 s with the settling time.
PROGRAM = """%
(5-axis test: mm and degrees; work origin on the head axis at the paper's depth)
G17 G21 G90 G94
G1 X20 Y5 A6 F3000
G1 X20 Y25 B-5
G4 P0.1
G1 X0 Y0 A0 B0
M2
%
"""


def scenario_text(program: Path) -> str:
    """The program with a random push (the disturbance injector) and 0.3 s of settling."""
    return f"""/**:
  ros__parameters:
    scenario:
      name: tcp_test
      duration_s: 0.0
      trajectory:
        type: program
        file: {program}
        work_offset_m: [0.0, 0.0, -0.5]
        settle_s: 0.3
      disturbance:
        type: uniform_random
        min_n: 0.0
        max_n: 300.0
        direction: [0.0, 1.0, 0.0]
        hold_s: 0.1
        seed: 2
"""


def bringup(folder: Path, name: str, *args: str) -> dict[str, Any]:
    """bringup's JSON of a run of the six nodes in one process (``--composed``: their bag
    holds the six processes' messages, test_faults; a third of the CPU)."""
    out = subprocess.run(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--output-dir', str(folder),
         '--name', name, '--quiet', '--json', '--timeout-s', '200', '--composed', *args],
        capture_output=True, text=True, timeout=300, env=isolated_env(unique_domain()),
        cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout[out.stdout.index('{'):])


messages = bag_messages


# -- head_only: today's bags -------------------------------------------------------------------

@pytest.fixture(scope='module')
def head_only(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp('head_only')
    legacy_gains = folder / 'legacy_gains.yaml'  # computed torque's defaults of that day
    legacy_gains.write_text('/**:\n  ros__parameters:\n    controller:\n      computed_torque:\n'
                            '        kp: [2000.0, 2000.0, 2000.0]\n'
                            '        kd: [89.44, 89.44, 89.44]\n')
    result = bringup(folder, 'again', '--scenario', str(DATA / 'legacy_head_only.yaml'),
                     '--params-file', 'computed_torque.yaml', '--params-file', str(legacy_gains))
    return {'bag': Path(result['bag']), 'result': result}


@pytest.mark.graph
def test_head_only_run_reproduces_the_bag_of_the_head_alone(head_only: dict[str, Any]) -> None:
    """test/data/legacy_head_only_bag was recorded at a741f7a, before the 5-DOF machine
    (joint_states of rod_1..3, tip/state a PointStamped): the same scenario and gains now give the
    same rod lengths (1e-12 m), forces (1e-9 N) and tips, the gantry clamped at 0."""
    legacy, now = load_run(DATA / 'legacy_head_only_bag'), load_run(head_only['bag'])
    assert legacy.tilts is None and now.tilts is not None  # PointStamped, PoseStamped
    assert now.rod_lengths.shape == legacy.rod_lengths.shape == (600, 3)
    np.testing.assert_allclose(now.rod_lengths, legacy.rod_lengths, rtol=0, atol=1e-12)
    np.testing.assert_allclose(now.rod_forces, legacy.rod_forces, rtol=0, atol=1e-9)
    np.testing.assert_allclose(now.tip, legacy.tip, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(now.tip_reference, legacy.tip_reference)
    np.testing.assert_array_equal(now.gantry, 0.0)
    np.testing.assert_array_equal(now.gantry_forces, 0.0)
    states = messages(head_only['bag'], '/joint_states')
    assert list(states[0].name) == ['gantry_x', 'gantry_y', 'rod_1', 'rod_2', 'rod_3']


@pytest.mark.graph
def test_head_only_bag_holds_the_encoders_and_the_markers_at_30_hz(
        head_only: dict[str, Any]) -> None:
    bag = head_only['bag']
    encoders = messages(bag, '/sensors/gantry_encoders')
    assert len(encoders) == 600 and all(list(m.position) == [0.0, 0.0] for m in encoders)
    markers = messages_of_markers(bag)
    # k = 0 and every k where floor(0.03 k) steps up: 18 in 600 steps
    expected = [0] + [k for k in range(1, 600) if math.floor(0.03 * k) > math.floor(0.03 * (k - 1))]
    assert [k for k, _ in markers] == expected and len(expected) == 18
    joints = {stamp_ns(m.header.stamp): m for m in messages(bag, '/joint_states')}
    kin = MachineKinematics(MACHINE)
    for k, array in markers[:3]:
        tool = {(m.ns, m.id): m for m in array.markers}[('tool', 1)]
        tip = kin.tool_pose(np.array(joints[step_stamp(k, RATE_HZ)].position))[0]
        np.testing.assert_allclose([tool.pose.position.x, tool.pose.position.y,
                                    tool.pose.position.z], tip, rtol=0, atol=1e-9)


def messages_of_markers(bag: Path) -> list[tuple[int, Any]]:
    """(step, MarkerArray) of machine/markers, by the step its markers are stamped with."""
    out = []
    for array in bag_messages(bag, '/machine/markers', by_stamp=False):
        stamps = {stamp_ns(m.header.stamp) for m in array.markers}
        assert len(stamps) == 1
        out.append((round(stamps.pop() * RATE_HZ / 1e9), array))
    return sorted(out, key=lambda x: x[0])


# -- tcp: the graph equals the core loop ---------------------------------------------------------

@pytest.fixture(scope='module')
def tcp_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp('tcp')
    program = folder / 'tilts.ngc'
    program.write_text(PROGRAM)
    scenario = folder / 'tcp_test.yaml'
    scenario.write_text(scenario_text(program))
    result = bringup(folder, 'tcp', '--kinematics', 'tcp', '--scenario', str(scenario),
                     '--params-file', 'computed_torque.yaml')
    return {'bag': Path(result['bag']), 'result': result, 'program': program,
            'scenario': scenario}


def core_run(tcp_run: dict[str, Any]) -> Any:
    scenario = load_scenario(tcp_run['scenario'])
    planned = load_program_run(scenario.trajectory, TCP, RATE_HZ, mode='tcp')
    steps = round(planned.end_s * RATE_HZ)
    law = load_controller_config(config_file('computed_torque.yaml')).make_machine_law(TCP)
    return simulate_machine(TCP, law, planned.path.tool_sample, steps / RATE_HZ,
                            rate_hz=RATE_HZ, mode='tcp',
                            disturbance=scenario.make_disturbance())


@pytest.mark.graph
def test_a_tcp_run_through_the_graph_equals_the_core_loop_bit_for_bit(
        tcp_run: dict[str, Any]) -> None:
    core = core_run(tcp_run)
    bag = tcp_run['bag']
    states, commands = messages(bag, '/joint_states'), messages(bag, '/rod_forces/command')
    assert len(states) == len(commands) == len(core.time_s)
    np.testing.assert_array_equal([m.position for m in states], core.joints)
    np.testing.assert_array_equal([m.velocity for m in states], core.joint_rates)
    np.testing.assert_array_equal([m.effort for m in commands], core.efforts)
    # the state's effort is the one applied over the period before it (none saturated)
    np.testing.assert_array_equal([m.effort for m in states[1:]], core.efforts[:-1])
    tips = messages(bag, '/tip/state')
    np.testing.assert_array_equal([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                                   for m in tips], core.tip)
    np.testing.assert_array_equal(
        [[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
          m.pose.orientation.w] for m in tips], [tool_quaternion(a, b) for a, b in core.tilts])
    refs = messages(bag, '/tip/reference')[:len(core.time_s)]
    np.testing.assert_array_equal([[p.transforms[0].translation.x, p.transforms[0].translation.y,
                                    p.transforms[0].translation.z] for m in refs
                                   for p in m.points], core.tip_reference)
    carried = [tilts_of_quaternion(r.x, r.y, r.z, r.w) for r in
               (m.points[0].transforms[0].rotation for m in refs)]
    np.testing.assert_array_equal(carried, core.tilt_reference)
    # the gantry carried the tip and the head tilted as programmed
    assert np.abs(core.joints[:, 0]).max() > 0.01 and np.abs(core.joints[:, 1]).max() > 0.01
    assert np.degrees(np.abs(core.tilt_reference[:, 0]).max()) == pytest.approx(6.0, abs=1e-9)
    assert np.degrees(core.tilt_reference[:, 1].min()) == pytest.approx(-5.0, abs=1e-9)
    assert tcp_run['result']['warnings'] == []
    # the loop's record of the push is what the plant applied (/disturbance/applied)
    applied = messages(bag, '/disturbance/applied')
    assert core.applied_force is not None and np.abs(core.applied_force).max() > 100.0
    np.testing.assert_array_equal([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                                   for m in applied], core.applied_force)


@pytest.mark.graph
def test_a_tcp_run_keeps_every_limit(tcp_run: dict[str, Any]) -> None:
    bag = tcp_run['bag']
    m = TCP
    efforts = np.array([c.effort for c in messages(bag, '/rod_forces/command')])
    limits = [m.gantry_x_force_max_n, m.gantry_y_force_max_n, *[m.rod_force_max_n] * 3]
    assert np.all(np.abs(efforts) <= limits)
    joints = np.array([s.position for s in messages(bag, '/joint_states')])
    assert np.all((joints[:, 0] >= m.gantry_x_min_m) & (joints[:, 0] <= m.gantry_x_max_m))
    assert np.all((joints[:, 1] >= m.gantry_y_min_m) & (joints[:, 1] <= m.gantry_y_max_m))
    assert np.all((joints[:, 2:] >= m.rod_length_min_m) & (joints[:, 2:] <= m.rod_length_max_m))
    # the references (the planner's) within every joint's rate and acceleration limit
    points = [r.points[0] for r in messages(bag, '/joint_reference')]
    rates = np.abs([p.velocities for p in points])
    accs = np.abs([p.accelerations for p in points])
    vmax = [m.gantry_x_velocity_max_m_s, m.gantry_y_velocity_max_m_s,
            *[m.rod_velocity_max_m_s] * 3]
    amax = [m.gantry_x_acceleration_max_m_s2, m.gantry_y_acceleration_max_m_s2,
            *[m.rod_acceleration_max_m_s2] * 3]
    assert np.all(rates <= np.array(vmax) * (1 + 1e-9))
    assert np.all(accs <= np.array(amax) * (1 + 1e-9))


@pytest.mark.graph
def test_analyze_reports_the_tool_axis_error_of_a_tcp_run(tcp_run: dict[str, Any],
                                                          tmp_path: Path) -> None:
    from engraver_ros.analysis import analyze_bag

    metrics = analyze_bag(tcp_run['bag'], out_dir=tmp_path).metrics
    core = core_run(tcp_run)
    angle = tool_axis_angle(core.tilt_reference, core.tilts)
    tool = metrics['tool_axis']
    assert tool['max_rad'] == pytest.approx(float(angle.max()), rel=1e-9)
    assert tool['rms_rad'] == pytest.approx(float(np.sqrt(np.mean(angle ** 2))), rel=1e-9)
    assert tool['max_rad'] > 0.0 and tool['settled_max_rad'] <= tool['max_rad']
    assert metrics['kinematics'] == 'tcp'
    from engraver_ros.analysis.report import format_metrics

    text = format_metrics(metrics)
    expected = f'tool axis error (programmed to true tool axis, tcp): max {angle.max() * 1e3:.4f}'
    assert expected in text
    assert 'gantry forces (commanded): gantry_x' in text
    assert metrics['gantry_forces']['gantry_x']['max_n'] == pytest.approx(
        float(core.efforts[:, 0].max()))


@pytest.mark.graph
def test_animate_draws_the_tcp_run(tcp_run: dict[str, Any], tmp_path: Path) -> None:
    from PIL import Image

    from engraver_ros.cli import main

    out = tmp_path / 'run.gif'
    assert main(['animate', str(tcp_run['bag']), '-o', str(out), '--max-frames', '3']) == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 3


# -- the nodes in tcp, one process ---------------------------------------------------------------

@pytest.mark.graph
def test_inverse_kinematics_takes_the_tilts_in_tcp_and_refuses_them_in_head_only() -> None:
    sample = TipSample(0.0, np.array([0.02, -0.01, -0.49]), np.array([0.01, 0.02, -0.003]),
                       np.array([0.1, -0.2, 0.05]))
    tilts = (0.05, -0.08, 0.1, 0.2, -0.3, 0.4)
    for machine, expect_ok in ((TCP, True), (MACHINE, False)):
        ik_converts(machine, expect_ok, sample, tilts)


def ik_converts(machine: Any, expect_ok: bool, sample: TipSample,
                tilts: tuple[float, ...]) -> None:
    """One tilted reference through an IK node of ``machine``: converted bit for bit as
    the core (tcp), or dropped and counted (head_only)."""
    with ros_context() as (ctx, ex):
        ik = InverseKinematics(context=ctx, parameter_overrides=machine_overrides(
            kinematics=machine.kinematics))
        tap = Node('tap', context=ctx)
        pub = tap.create_publisher(MultiDOFJointTrajectory, 'tip/reference', REFERENCE_QOS)
        got: list[JointTrajectory] = []
        tap.create_subscription(JointTrajectory, 'joint_reference', got.append,
                                REFERENCE_QOS)
        ex.add_node(ik)
        ex.add_node(tap)
        assert spin_until(ex, lambda: ik.count_publishers('tip/reference') >= 1)
        pub.publish(tip_reference_msg(0, sample, tilts=tilts))
        if expect_ok:
            assert spin_until(ex, lambda: len(got) == 1)
            a, b = tilts_of_quaternion(*tool_quaternion(tilts[0], tilts[1]))
            q, qd, qdd = MachineKinematics(TCP, 'tcp').joint_motion_of_tool(
                sample.position, sample.velocity, sample.acceleration, a, b, tilts[2:4],
                tilts[4:6])
            point = got[0].points[0]
            np.testing.assert_array_equal(point.positions, q)
            np.testing.assert_array_equal(point.velocities, qd)
            np.testing.assert_array_equal(point.accelerations, qdd)
            assert abs(q[0]) > 0.01  # the gantry takes the tilted tool's offset
        else:
            counters = ik.diagnostics.counters
            assert spin_until(ex, lambda: counters.get(
                'dropped_bad_reference_head_only_tilt') == 1)
            assert got == []
        ik.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_controller_in_tcp_is_the_five_joint_law() -> None:
    with ros_context() as (ctx, ex):
        node = Controller(context=ctx, parameter_overrides=[
            *machine_overrides(kinematics='tcp'), Parameter('controller.law', value='pd')])
        tap = Node('tap', context=ctx)
        refs = tap.create_publisher(JointTrajectory, 'joint_reference', REFERENCE_QOS)
        states = tap.create_publisher(JointState, 'joint_states', DATA_QOS)
        got: list[JointState] = []
        tap.create_subscription(JointState, 'rod_forces/command', got.append, LOCKSTEP_QOS)
        ex.add_node(node)
        ex.add_node(tap)
        assert spin_until(ex, lambda: node.count_publishers('joint_states') >= 1
                          and tap.count_subscribers('rod_forces/command') >= 1)
        bad = node.set_parameters_atomically([Parameter('controller.pd.gantry_kp',
                                                        value=[1.0, 2.0, 3.0])])
        assert not bad.successful and 'needs 2 values (one per gantry axis)' in bad.reason
        assert node.set_parameters_atomically([Parameter('controller.pd.gantry_kp',
                                                         value=[3e4, 5e4])]).successful
        q = [0.01, -0.02, 0.38, 0.36, 0.39]
        ref = ([0.012, -0.018, 0.381, 0.359, 0.392], [0.01, 0.0, 0.0, 0.01, -0.01],
               [0.0] * 5)
        refs.publish(joint_reference_msg(step_stamp(3, RATE_HZ), ref))
        states.publish(joint_state(step_stamp(3, RATE_HZ), q, [0.001] * 5))
        assert spin_until(ex, lambda: len(got) == 1)
        config = load_controller_config(config_file('pd.yaml'))
        config.gantry_gains['pd'] = ([3e4, 5e4], config.gantry_gains['pd'][1])
        law = config.make_machine_law(TCP, 'pd')
        expected = law.command_values(tuple(ref[0]), tuple(ref[1]), tuple(ref[2]), tuple(q),
                                      (0.001,) * 5)
        np.testing.assert_array_equal(got[0].effort, expected)
        assert got[0].effort[0] == pytest.approx(3e4 * 0.002 + 1.4e4 * 0.009)
        node.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_head_only_plant_refuses_a_gantry_effort() -> None:
    with ros_context() as (ctx, ex):
        plant = PlantSimulator(context=ctx, parameter_overrides=[
            *machine_overrides(), Parameter('start_delay_s', value=0.0)])
        tap, got, cmd = tap_plant(ctx, ex, plant)
        assert spin_until(ex, lambda: len(got) == 1)
        cmd.publish(joint_state(0, efforts=[5.0, 0.0, -200.0, -200.0, -200.0]))
        counters = plant.diagnostics.counters
        assert spin_until(ex, lambda: counters.get('dropped_bad_command_clamped_gantry') == 1)
        assert plant.plant.steps == 0  # the plant still waits for a command it can apply
        cmd.publish(joint_state(0, efforts=[0.0, 0.0, -200.0, -200.0, -200.0]))
        assert spin_until(ex, lambda: len(got) == 2)
        assert list(got[1].effort) == [0.0, 0.0, -200.0, -200.0, -200.0]
        plant.destroy_node()
        tap.destroy_node()


@pytest.mark.graph
def test_sensor_node_markers_follow_the_joints_at_their_steps() -> None:
    with ros_context() as (ctx, ex):
        node = SensorNode(context=ctx, parameter_overrides=[
            *machine_overrides(kinematics='tcp'), Parameter('markers.rate_hz', value=100.0)])
        tap = Node('tap', context=ctx)
        pub = tap.create_publisher(JointState, 'joint_states', DATA_QOS)
        got: list[MarkerArray] = []
        tap.create_subscription(MarkerArray, 'machine/markers', got.append, DATA_QOS)
        ex.add_node(node)
        ex.add_node(tap)
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1
                          and tap.count_publishers('machine/markers') >= 1)
        kin = MachineKinematics(TCP, 'tcp')
        qs = [kin.joints_of_tool([0.001 * k, 0.02, -0.5], 0.0, 0.01 * k) for k in range(25)]
        for k, q in enumerate(qs):
            pub.publish(joint_state(step_stamp(k, RATE_HZ), q, [0.0] * 5, [0.0] * 5))
        assert spin_until(ex, lambda: len(got) == 3)  # steps 0, 10, 20 at 100 Hz
        for k, array in zip((0, 10, 20), got, strict=True):
            by_id = {(m.ns, m.id): m for m in array.markers}
            tip = by_id[('tool', 1)].pose.position
            np.testing.assert_allclose([tip.x, tip.y, tip.z], [0.001 * k, 0.02, -0.5],
                                       atol=1e-9)
            assert stamp_ns(array.markers[0].header.stamp) == step_stamp(k, RATE_HZ)
        assert len(by_id[('tool_path', 0)].points) == 3
        node.destroy_node()
        tap.destroy_node()


def test_quaternions_of_the_tool_axis_round_trip() -> None:
    rng = np.random.default_rng(5)
    kin = MachineKinematics(TCP, 'tcp')
    for a, b in rng.uniform(-0.5, 0.5, (200, 2)):
        x, y, z, w = tool_quaternion(a, b)
        assert x * x + y * y + z * z + w * w == pytest.approx(1.0, abs=1e-15)
        back = tilts_of_quaternion(x, y, z, w)
        assert back == pytest.approx((a, b), abs=1e-15)
        # the quaternion's z axis is the tool axis R ez
        axis = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
        np.testing.assert_allclose(axis, kin.tool_axis(a, b), atol=1e-15)
    with pytest.raises(ValueError, match='not a unit quaternion'):
        tilts_of_quaternion(0.0, 0.0, 0.0, 2.0)
    with pytest.raises(ValueError, match='not upward'):
        tilts_of_quaternion(1.0, 0.0, 0.0, 0.0)


def test_the_5_axis_section_goes_before_reproduce_and_replaces_itself() -> None:
    from engraver_ros.studies.machine import MachineRun, machine_section, splice_section

    run = MachineRun('chamfer_lettering.ngc', 'pd', 35.5, 1e-4, 2e-3, 1e-5, 2e-4, 500.0,
                     -400.0, -20.0, (0.026, 0.18), 1.0)
    section = machine_section([run])
    assert section[0].startswith('## 4. The whole 5-DOF machine')
    row = next(line for line in section if line.startswith('| pd |'))
    assert row == '| pd | 35.50 | 0.1000 | 2.0000 | 0.0100 | 0.2000 | 500 | -400 .. -20 | 26, 180 |'
    text = '# R\n\n## 3. x\n\ntext\n\n## Reproduce\n\nmake paper\n'
    once = splice_section(text, section)
    assert once.index('## 3. x') < once.index('## 4. The whole') < once.index('## Reproduce')
    assert splice_section(once, section) == once  # replaced, not added again
    assert once.endswith('## Reproduce\n\nmake paper\n')

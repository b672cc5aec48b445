"""Visualization: the machine's world geometry, its markers, and the bag animation."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from rosbags.typesys import Stores, get_typestore

from engraver_ros.analysis import animate
from engraver_ros.analysis.animate import BagMotion, animate_bag, frame_times, load_motion
from engraver_ros.bag import BagError, BagWriter
from engraver_ros.core import MachineParams, WorkspaceError
from engraver_ros.core.machine_kinematics import MachineKinematics
from engraver_ros.viz import MachineGeometry, machine_geometry

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
RATE_HZ = 100.0
POSITION_TOL_M = 1e-9


def tool_poses(n: int, seed: int = 7) -> list[tuple[np.ndarray, float, float]]:
    """Random reachable tool poses: tip in world within the travel, tilts up to 0.3 rad."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        tip = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15),
                        rng.uniform(-0.58, -0.42)])
        out.append((tip, float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3))))
    return out


def joints_of(params: MachineParams, tip: np.ndarray, a: float, b: float) -> np.ndarray:
    return MachineKinematics(params, 'tcp').joints_of_tool(tip, a, b, check=False)


# -- geometry ---------------------------------------------------------------------------------

def test_geometry_invariants_at_random_poses(params: MachineParams) -> None:
    kin = MachineKinematics(params, 'tcp')
    for tip, a, b in tool_poses(40):
        q = joints_of(params, tip, a, b)
        g = machine_geometry(params, q, kinematics=kin)
        np.testing.assert_allclose(g.rod_lengths, q[2:], rtol=0, atol=POSITION_TOL_M)
        np.testing.assert_allclose(
            np.linalg.norm(g.platform_joints - g.static_joints, axis=1), q[2:], rtol=0,
            atol=POSITION_TOL_M)
        fk_tip, fk_a, fk_b = MachineKinematics(params).tool_pose(q, check=False)
        np.testing.assert_allclose(g.tool_tip, fk_tip, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.tool_tip, tip, rtol=0, atol=POSITION_TOL_M)
        np.testing.assert_allclose(g.head_pose[:2], (fk_a, fk_b), rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.base_origin, (q[0], q[1], 0.0), rtol=0, atol=0)
        # circles and joints on their radii, the platform's plane normal to the tool axis
        np.testing.assert_allclose(np.linalg.norm(g.static_joints - g.base_origin, axis=1),
                                   params.r1_m, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(g.platform_joints - g.platform_centre,
                                                  axis=1), params.r2_m, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(g.platform_circle - g.platform_centre,
                                                  axis=1), params.r2_m, atol=1e-12)
        np.testing.assert_allclose((g.platform_circle - g.platform_centre) @ g.tool_axis, 0.0,
                                   atol=1e-12)
        assert np.allclose(g.static_circle[:, 2], 0.0)
        # chain and tool on the axis: P = A1 - zp n, tip = P - Ld n
        np.testing.assert_allclose(g.platform_centre, g.base_origin - g.head_pose[2]
                                   * g.tool_axis, atol=1e-12)
        np.testing.assert_allclose(g.tool_tip, g.platform_centre - params.tool_length_m
                                   * g.tool_axis, atol=1e-12)
        assert math.isclose(float(np.linalg.norm(g.tool_axis)), 1.0, abs_tol=1e-12)
        # the carriage and the bridge follow the gantry; the frame holds the travel
        np.testing.assert_allclose(g.carriage[:4].mean(axis=0), g.base_origin, atol=1e-12)
        assert np.allclose(g.bridge[:, 1], q[1])
        assert g.frame[:, 0].min() < params.gantry_x_min_m < params.gantry_x_max_m \
            < g.frame[:, 0].max()
        np.testing.assert_allclose(g.frame[0], g.frame[-1])
        rods = g.rods
        assert rods.shape == (3, 2, 3)
        np.testing.assert_allclose(rods[:, 0], g.static_joints)
        np.testing.assert_allclose(rods[:, 1], g.platform_joints)


def test_translating_the_gantry_translates_every_head_point(params: MachineParams) -> None:
    head = ('base_origin', 'static_joints', 'static_circle', 'platform_centre',
            'platform_joints', 'platform_circle', 'tool_tip', 'carriage')
    fixed = ('frame', 'rails', 'travel')
    for tip, a, b in tool_poses(10, seed=3):
        q = joints_of(params, tip, a, b)
        at_home = machine_geometry(params, [0.0, 0.0, *q[2:]])
        moved = machine_geometry(params, q)
        shift = np.array([q[0], q[1], 0.0])
        for name in head:
            np.testing.assert_allclose(getattr(moved, name), getattr(at_home, name) + shift,
                                       rtol=0, atol=1e-12, err_msg=name)
        for name in fixed:
            np.testing.assert_array_equal(getattr(moved, name), getattr(at_home, name))
        np.testing.assert_allclose(moved.head_pose, at_home.head_pose, atol=1e-12)
        np.testing.assert_allclose(moved.tool_axis, at_home.tool_axis, atol=1e-12)


def test_geometry_is_read_only_and_checks_its_arguments(params: MachineParams) -> None:
    kin = MachineKinematics(params)
    g = machine_geometry(params, kin.joints_of_tool([0.0, 0.0, -0.5]))
    assert isinstance(g, MachineGeometry)
    with pytest.raises(ValueError, match='read-only'):
        g.tool_tip[0] = 1.0
    with pytest.raises(ValueError, match='q'):
        machine_geometry(params, [0.0, 0.0, 0.4])
    with pytest.raises(ValueError, match='q'):
        machine_geometry(params, [0.0, 0.0, 0.4, math.nan, 0.4])
    with pytest.raises(ValueError, match='kinematics'):
        machine_geometry(params, g.q, kinematics=MachineKinematics(MachineParams(r2_m=0.2)))
    with pytest.raises(WorkspaceError):  # a gantry outside its travel, with check
        machine_geometry(params, [1.0, 0.0, *g.q[2:]], check=True)
    far = machine_geometry(params, [1.0, 0.0, *g.q[2:]])  # drawn without check
    assert far.base_origin[0] == 1.0


# -- markers ----------------------------------------------------------------------------------

def test_markers_round_trip_with_fixed_unique_ids_at_the_geometry(params: MachineParams
                                                                  ) -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from engraver_ros.viz.markers import MARKERS, PathTrail, machine_markers

    tip, a, b = tool_poses(1, seed=11)[0]
    g = machine_geometry(params, joints_of(params, tip, a, b))
    trail = PathTrail(max_points=5)
    for k in range(8):
        trail.append(g.tool_tip + np.array([0.001 * k, 0.0, 0.0]))
    stamp_ns = 3 * 10**9 + 250_000_000
    msg = machine_markers(g, stamp_ns, path_points=trail.points())
    back = deserialize_message(serialize_message(msg), MarkerArray)
    assert back == msg
    keys = [(m.ns, m.id) for m in back.markers]
    assert keys == [(ns, mid) for ns, mid, _, _ in MARKERS]
    assert len(set(keys)) == len(keys)
    types = {(ns, mid): getattr(Marker, name) for ns, mid, name, _ in MARKERS}
    by = {(m.ns, m.id): m for m in back.markers}
    for m in back.markers:
        assert m.type == types[(m.ns, m.id)]
        assert m.header.frame_id == 'world'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (3, 250_000_000)
        assert m.action == Marker.ADD and m.scale.x > 0 and m.color.a > 0

    def xyz(m: Marker) -> np.ndarray:
        return np.array([[p.x, p.y, p.z] for p in m.points])

    np.testing.assert_array_equal(xyz(by[('rods', 0)]), g.rods.reshape(6, 3))
    np.testing.assert_array_equal(xyz(by[('static_platform', 1)]), g.static_joints)
    np.testing.assert_array_equal(xyz(by[('moving_platform', 1)]), g.platform_joints)
    np.testing.assert_array_equal(xyz(by[('moving_platform', 0)]), g.platform_circle)
    np.testing.assert_array_equal(xyz(by[('static_platform', 0)]), g.static_circle)
    np.testing.assert_array_equal(xyz(by[('chain', 0)]), g.chain)
    np.testing.assert_array_equal(xyz(by[('tool', 0)]), g.tool)
    np.testing.assert_array_equal(xyz(by[('gantry', 2)]), g.bridge)
    np.testing.assert_array_equal(xyz(by[('carriage', 0)]), g.carriage)
    np.testing.assert_array_equal(xyz(by[('gantry', 1)]), g.travel)
    frame_list = xyz(by[('gantry', 0)])
    assert len(frame_list) == 12  # 4 frame edges + 2 rails, 2 points each
    np.testing.assert_array_equal(frame_list[8:], g.rails.reshape(4, 3))
    pos = by[('tool', 1)].pose.position
    np.testing.assert_array_equal([pos.x, pos.y, pos.z], g.tool_tip)
    np.testing.assert_array_equal(xyz(by[('tool_path', 0)]), trail.points())
    assert len(trail.points()) == 5

    empty = machine_markers(g, 0, frame='map')
    path_marker = empty.markers[-1]
    assert path_marker.action == Marker.DELETE and empty.markers[0].header.frame_id == 'map'
    with pytest.raises(ValueError, match='stamp_ns'):
        machine_markers(g, -1)
    with pytest.raises(ValueError, match='frame'):
        machine_markers(g, 0, frame='')
    with pytest.raises(ValueError, match='path_points'):
        machine_markers(g, 0, path_points=np.zeros((3, 2)))


def test_path_trail_is_a_bounded_ring() -> None:
    from engraver_ros.viz.markers import PathTrail

    trail = PathTrail(max_points=3, min_spacing_m=0.01)
    assert trail.points().shape == (0, 3) and len(trail) == 0
    assert trail.append([0.0, 0.0, 0.0])
    assert not trail.append([0.005, 0.0, 0.0])  # closer than min_spacing_m
    for k in range(1, 6):
        assert trail.append([0.02 * k, 0.0, 0.0])
    np.testing.assert_allclose(trail.points()[:, 0], [0.06, 0.08, 0.10])
    trail.clear()
    assert len(trail) == 0
    with pytest.raises(ValueError, match='max_points'):
        PathTrail(max_points=1)
    with pytest.raises(ValueError, match='min_spacing_m'):
        PathTrail(min_spacing_m=-1.0)
    with pytest.raises(ValueError, match='tip'):
        trail.append([0.0, math.inf, 0.0])


# -- animation --------------------------------------------------------------------------------

def header(k: int) -> Any:
    ns = round(k * 1e9 / RATE_HZ)
    return T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
        frame_id='world')


def vector(v: np.ndarray) -> Any:
    return T['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def reference(k: int, tip: np.ndarray) -> Any:
    twist = T['geometry_msgs/msg/Twist'](linear=vector(np.zeros(3)), angular=vector(np.zeros(3)))
    point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[T['geometry_msgs/msg/Transform'](
            translation=vector(tip),
            rotation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))],
        velocities=[twist], accelerations=[twist],
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    return T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
        header=header(k), joint_names=['tool_tip'], points=[point])


def write_run(path: Path, n: int = 100, gantry: bool = True, machine: bool = True) -> Path:
    """A bag of ``n`` samples at RATE_HZ: the tip on a circle, the gantry (tcp) moving."""
    params = MachineParams()
    kin = MachineKinematics(params, 'tcp' if gantry else 'head_only')
    custom = {'rate_hz': str(RATE_HZ)}
    if machine:
        custom['machine'] = json.dumps(params.as_parameters())
    writer = BagWriter(path, custom_data=custom)

    def put(topic: str, msg: object, k: int) -> None:
        msgtype = type(msg).__msgtype__  # type: ignore[attr-defined]
        writer.write(topic, msgtype, round(k * 1e9 / RATE_HZ),
                     bytes(TS.serialize_cdr(msg, msgtype)))

    for k in range(n):
        w = 2 * math.pi * k / n
        centre = np.array([0.1 * k / n, -0.05 * k / n, -0.5]) if gantry else np.array(
            [0.0, 0.0, -0.5])
        ref = centre + np.array([0.05 * math.sin(w), 0.05 * math.cos(w), 0.0])
        true = ref + np.array([0.0005, 0.0, 0.0])
        q = kin.joints_of_tool(true)
        names, pos = (['gantry_x', 'gantry_y', 'rod_1', 'rod_2', 'rod_3'], q) if gantry \
            else (['rod_3', 'rod_1', 'rod_2'], q[[4, 2, 3]])  # by name, in any order
        put('/joint_states', T['sensor_msgs/msg/JointState'](
            header=header(k), name=names, position=np.asarray(pos, float),
            velocity=np.zeros(len(names)), effort=np.zeros(len(names))), k)
        put('/tip/reference', reference(k, ref), k)
        put('/tip/state', T['geometry_msgs/msg/PointStamped'](
            header=header(k), point=T['geometry_msgs/msg/Point'](
                x=float(true[0]), y=float(true[1]), z=float(true[2]))), k)
    writer.close()
    return path


def frames(image: Any) -> int:
    """Frames in an open GIF."""
    return int(image.n_frames)


def test_load_motion_reads_joints_by_name(tmp_path: Path) -> None:
    motion = load_motion(write_run(tmp_path / 'five', n=50))
    assert motion.has_gantry and motion.joints.shape == (50, 5)
    assert motion.reference.shape == (50, 3) and motion.tip is not None
    # a vertical tool in tcp mode: the gantry carries the tip's x, y
    np.testing.assert_allclose(motion.joints[:, :2], motion.tip[:, :2], atol=1e-12)
    assert math.isclose(motion.duration_s, 0.5, rel_tol=1e-9)
    g = machine_geometry(motion.params, motion.joints[7])
    np.testing.assert_allclose(g.tool_tip, motion.tip[7], atol=POSITION_TOL_M)
    old = load_motion(write_run(tmp_path / 'three', n=20, gantry=False))
    assert not old.has_gantry and np.all(old.joints[:, :2] == 0.0)
    g = machine_geometry(old.params, old.joints[5])
    assert old.tip is not None
    np.testing.assert_allclose(g.tool_tip, old.tip[5], atol=POSITION_TOL_M)


def test_frames_are_sampled_in_sim_time() -> None:
    # a 7 s run at 1 kHz (7000 states, stamps 0 .. 6.999 s) at 30 fps: 210 frames
    t = np.arange(7000) / 1000.0
    motion = BagMotion(params=MachineParams(), state_time_s=t, joints=np.zeros((7000, 5)),
                       has_gantry=True, reference_time_s=t, reference=np.zeros((7000, 3)),
                       tip_time_s=None, tip=None)
    times = frame_times(motion, 1.0 / 30.0)
    assert len(times) == 210 and times[0] == 0.0
    assert math.isclose(times[-1], 209 / 30.0)
    assert len(frame_times(motion, 2.0 / 30.0)) == 105  # speed 2


def test_animate_writes_a_gif_with_one_frame_per_sample_time(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]
                                                             ) -> None:
    bag = write_run(tmp_path / 'run', n=100)  # 1 s
    out = animate_bag(bag, tmp_path / 'run.gif', fps=6.0, dpi=40)
    with Image.open(out) as im:
        assert im.format == 'GIF' and frames(im) == 6
    text = capsys.readouterr().out
    assert 'wrote' in text and 'gantry' not in text
    # the default output beside the bag, the frame cap said
    assert animate.main([str(bag), '--fps', '30', '--max-frames', '3', '--dpi', '40']) == 0
    with Image.open(tmp_path / 'run.analysis' / 'animation.gif') as im:
        assert frames(im) == 3
    assert 'capped at max_frames = 3' in capsys.readouterr().out


def test_animate_an_old_three_joint_bag_says_the_gantry_is_at_home(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_run(tmp_path / 'old', n=40, gantry=False)
    out = tmp_path / 'old.gif'
    assert animate.main([str(bag), '-o', str(out), '--every', '0.2', '--dpi', '40']) == 0
    with Image.open(out) as im:
        assert frames(im) == 2
    assert 'the gantry is drawn at home (0, 0)' in capsys.readouterr().out


def test_animate_bad_bags_exit_2_with_one_line(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    def fails(argv: list[str], *needles: str) -> None:
        assert animate.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith('engraver: error:') and '\n' not in err
        for needle in needles:
            assert needle in err

    fails([str(tmp_path / 'none')], 'does not exist')
    not_a_bag = tmp_path / 'plain'
    not_a_bag.mkdir()
    fails([str(not_a_bag)], 'no metadata.yaml')
    fails([str(write_run(tmp_path / 'nomachine', n=5, machine=False))], "'machine'")
    bag = write_run(tmp_path / 'ok', n=5)
    fails([str(bag), '-o', str(tmp_path / 'x.png')], '.gif or .mp4')
    fails([str(bag), '--fps', '0'], 'fps')
    from matplotlib.animation import FFMpegWriter

    monkeypatch.setattr(FFMpegWriter, 'isAvailable', classmethod(lambda cls: False))
    fails([str(bag), '-o', str(tmp_path / 'x.mp4')], 'ffmpeg', 'not installed', '.gif')
    with pytest.raises(BagError, match='/joint_states'):
        empty = BagWriter(tmp_path / 'empty', custom_data={
            'machine': json.dumps(MachineParams().as_parameters())})
        empty.close()
        load_motion(tmp_path / 'empty')

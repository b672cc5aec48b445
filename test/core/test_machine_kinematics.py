"""The 5-DOF machine's kinematics: round trips, Jacobians, limits, head_only == head."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from engraver_ros.core import Kinematics, MachineParams, WorkspaceError
from engraver_ros.core.machine_kinematics import MachineKinematics

H = 1e-6
MODES = ('head_only', 'tcp')


def fd_jacobian(fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                h: float = H) -> np.ndarray:
    """Central-difference Jacobian of fn at x."""
    cols = [(fn(x + h * e) - fn(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    return np.array(cols).T


def random_poses(params: MachineParams, n: int, seed: int) -> list[np.ndarray]:
    """Head poses inside the workspace, margin kept from every limit."""
    rng = np.random.default_rng(seed)
    kin = Kinematics(params)
    out: list[np.ndarray] = []
    tmax = 0.9 * params.tilt_max_rad
    while len(out) < n:
        pose = np.array([rng.uniform(-tmax, tmax), rng.uniform(-tmax, tmax),
                         rng.uniform(params.zp_min_m + 0.01, params.zp_max_m - 0.01)])
        lengths = kin.rod_lengths(pose)
        if (kin.workspace_violation(pose) is None
                and lengths.min() > params.rod_length_min_m + 0.005
                and lengths.max() < params.rod_length_max_m - 0.005):
            out.append(pose)
    return out


def random_gantry(params: MachineParams, rng: np.random.Generator) -> tuple[float, float]:
    return (rng.uniform(0.9 * params.gantry_x_min_m, 0.9 * params.gantry_x_max_m),
            rng.uniform(0.9 * params.gantry_y_min_m, 0.9 * params.gantry_y_max_m))


def tool_vector(mk: MachineKinematics, q: np.ndarray, extra: float = 0.0,
                seed: np.ndarray | None = None) -> np.ndarray:
    tip, a, b = mk.tool_pose(q, tool_length_extra_m=extra, seed=seed, check=False)
    return np.array([*tip, a, b])


def test_bad_mode_raises(params: MachineParams) -> None:
    with pytest.raises(ValueError, match='mode'):
        MachineKinematics(params, 'gantry_only')
    for mode in MODES:
        assert MachineKinematics(params, mode).mode == mode


@pytest.mark.parametrize('extra', [0.0, 0.025])
def test_round_trip_joints_tool_joints_tcp(params: MachineParams, extra: float) -> None:
    mk = MachineKinematics(params, 'tcp')
    rng = np.random.default_rng(1)
    n_ok = 0
    for pose in random_poses(params, 40, 2):
        x_g, y_g = random_gantry(params, rng)
        q = np.array([x_g, y_g, *mk.head.rod_lengths(pose)])
        tip, a, b = mk.tool_pose(q, tool_length_extra_m=extra, seed=pose)
        assert a == pytest.approx(pose[0], abs=1e-12)
        assert b == pytest.approx(pose[1], abs=1e-12)
        back = mk.joints_of_tool(tip, a, b, tool_length_extra_m=extra)
        np.testing.assert_allclose(back, q, rtol=0, atol=1e-12)
        n_ok += 1
    assert n_ok == 40


def test_round_trip_tool_joints_tool_tcp(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'tcp')
    rng = np.random.default_rng(3)
    for pose in random_poses(params, 40, 4):
        x_g, y_g = random_gantry(params, rng)
        tip = Kinematics(params).pose_to_tip(pose) + np.array([x_g, y_g, 0.0])
        q = mk.joints_of_tool(tip, pose[0], pose[1])
        np.testing.assert_allclose(q[:2], [x_g, y_g], rtol=0, atol=1e-12)
        tip2, a2, b2 = mk.tool_pose(q)
        np.testing.assert_allclose(tip2, tip, rtol=0, atol=1e-12)
        assert a2 == pytest.approx(pose[0], abs=1e-12)
        assert b2 == pytest.approx(pose[1], abs=1e-12)


def test_round_trips_head_only(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'head_only')
    for pose in random_poses(params, 40, 5):
        q = np.array([0.0, 0.0, *mk.head.rod_lengths(pose)])
        tip, a, b = mk.tool_pose(q)
        back = mk.joints_of_tool(tip)
        np.testing.assert_allclose(back, q, rtol=0, atol=1e-12)
        # Requested tilts equal to the head's are accepted.
        np.testing.assert_allclose(mk.joints_of_tool(tip, a, b), q, rtol=0, atol=1e-12)
        tip2, a2, b2 = mk.tool_pose(back)
        np.testing.assert_allclose(tip2, tip, rtol=0, atol=1e-12)
        assert (a2, b2) == pytest.approx((a, b), abs=1e-12)


def test_head_only_equals_head_kinematics_exactly(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'head_only')
    head = Kinematics(params)
    for pose in random_poses(params, 30, 6):
        tip = head.pose_to_tip(pose)
        q = mk.joints_of_tool(tip)
        assert q[0] == 0.0 and q[1] == 0.0
        assert np.array_equal(q[2:], head.rod_lengths(head.tip_to_pose(tip)))
        fk_pose = head.pose_from_rod_lengths(q[2:], seed=pose)
        tip_fk, a, b = mk.tool_pose(q, seed=pose)
        assert np.array_equal(tip_fk, head.pose_to_tip(fk_pose))
        assert (a, b) == (fk_pose[0], fk_pose[1])
        vel, acc = np.array([0.01, -0.02, 0.005]), np.array([0.3, 0.1, -0.2])
        qm, qdm, qddm = mk.joint_motion_of_tool(tip, vel, acc)
        lengths, rates, accels = head.rod_motion_from_tip(tip, vel, acc)
        assert np.array_equal(qm[2:], lengths) and not qm[:2].any()
        assert np.array_equal(qdm[2:], rates) and not qdm[:2].any()
        assert np.array_equal(qddm[2:], accels) and not qddm[:2].any()


def test_tcp_vertical_tool_gantry_carries_xy(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'tcp')
    head = Kinematics(params)
    for tip in ([0.1, -0.05, -0.5], [-0.2, 0.15, -0.45], [0.0, 0.0, -0.55]):
        pose, x_g, y_g = mk.head_pose_of_tool(tip)
        assert pose[0] == 0.0 and pose[1] == 0.0
        assert pose[2] == pytest.approx(-tip[2] - params.tool_length_m, abs=1e-15)
        assert (x_g, y_g) == pytest.approx((tip[0], tip[1]), abs=1e-15)
        q = mk.joints_of_tool(tip, None, None)
        np.testing.assert_allclose(q[2:], head.rod_lengths([0.0, 0.0, pose[2]]), atol=1e-15)
        # The head alone hangs the tip straight below A1.
        np.testing.assert_allclose(head.pose_to_tip(pose), [0.0, 0.0, tip[2]], atol=1e-15)


@pytest.mark.parametrize('extra', [0.0, 0.01])
def test_tcp_tilted_tool_axis_and_tip(params: MachineParams, extra: float) -> None:
    mk = MachineKinematics(params, 'tcp')
    tip = np.array([0.05, -0.03, -0.5])
    for a, b in ((0.2, 0.0), (0.0, -0.25), (0.15, 0.3), (-0.3, -0.1)):
        q = mk.joints_of_tool(tip, a, b, tool_length_extra_m=extra)
        tip2, a2, b2 = mk.tool_pose(q, tool_length_extra_m=extra)
        np.testing.assert_allclose(tip2, tip, rtol=0, atol=1e-12)
        assert (a2, b2) == pytest.approx((a, b), abs=1e-12)
        # Axis R ez with R = Rx(a) Ry(b).
        rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
        n = (rx @ ry)[:, 2]
        np.testing.assert_allclose(mk.tool_axis(a, b), n, atol=1e-15)
        # The tool lies on the axis through the base_link origin (x_g, y_g, 0): the tip
        # is |tip - origin| = zp + Ld + extra below it along -n.
        origin = np.array([q[0], q[1], 0.0])
        pose, _, _ = mk.head_pose_of_tool(tip, a, b, tool_length_extra_m=extra)
        np.testing.assert_allclose(tip - origin, -(pose[2] + params.tool_length_m + extra) * n,
                                   atol=1e-15)
        # The gantry takes the tip's lateral offset of the tilted tool.
        assert q[0] != pytest.approx(tip[0], abs=1e-3) or b == 0.0
        assert q[1] != pytest.approx(tip[1], abs=1e-3) or a == 0.0


@pytest.mark.parametrize('mode', MODES)
def test_jacobian_against_finite_differences(params: MachineParams, mode: str) -> None:
    mk = MachineKinematics(params, mode)
    rng = np.random.default_rng(7)
    for pose in random_poses(params, 8, 8):
        x_g, y_g = random_gantry(params, rng) if mode == 'tcp' else (0.0, 0.0)
        q = np.array([x_g, y_g, *mk.head.rod_lengths(pose)])
        for extra in (0.0, 0.02):
            jac = mk.jacobian(q, tool_length_extra_m=extra, seed=pose)
            def fk(x: np.ndarray, e: float = extra, p: np.ndarray = pose) -> np.ndarray:
                return tool_vector(mk, x, e, seed=p)
            fd = fd_jacobian(fk, q)
            np.testing.assert_allclose(jac, fd, rtol=0, atol=2e-7)
            qd = rng.normal(size=5) * 0.05
            np.testing.assert_allclose(mk.tool_velocity(q, qd, extra, seed=pose), jac @ qd,
                                       rtol=0, atol=1e-15)


def tcp_trajectory(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                      np.ndarray, np.ndarray, np.ndarray]:
    """A smooth tool motion: tip, its velocity, acceleration; tilts, their rates, accels."""
    w = np.array([1.0, 1.3, 0.7])
    amp = np.array([0.1, 0.08, 0.03])
    ph = np.array([0.0, 0.5, 1.0])
    c = np.array([0.02, -0.01, -0.5])
    tip = c + amp * np.sin(w * t + ph)
    vel = amp * w * np.cos(w * t + ph)
    acc = -amp * w * w * np.sin(w * t + ph)
    tw, tamp, tph = np.array([0.9, 1.1]), np.array([0.2, 0.15]), np.array([0.3, -0.4])
    tilt = tamp * np.sin(tw * t + tph)
    trate = tamp * tw * np.cos(tw * t + tph)
    tacc = -tamp * tw * tw * np.sin(tw * t + tph)
    return tip, vel, acc, tilt, trate, tacc


def head_only_trajectory(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's circle, off centre and with a vertical ripple."""
    w = 2.0 * math.pi / 7.0
    tip = np.array([0.1 * math.sin(w * t), 0.1 * math.cos(w * t),
                    -0.5 + 0.01 * math.sin(3 * w * t)])
    vel = np.array([0.1 * w * math.cos(w * t), -0.1 * w * math.sin(w * t),
                    0.03 * w * math.cos(3 * w * t)])
    acc = np.array([-0.1 * w * w * math.sin(w * t), -0.1 * w * w * math.cos(w * t),
                    -0.09 * w * w * math.sin(3 * w * t)])
    return tip, vel, acc


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('extra', [0.0, 0.025])
def test_joint_motion_against_finite_differences(params: MachineParams, mode: str,
                                                 extra: float) -> None:
    mk = MachineKinematics(params, mode)
    h = 1e-5

    def motion(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if mode == 'tcp':
            tip, vel, acc, tilt, trate, tacc = tcp_trajectory(t)
            return mk.joint_motion_of_tool(tip, vel, acc, tilt[0], tilt[1], trate, tacc,
                                           tool_length_extra_m=extra)
        tip, vel, acc = head_only_trajectory(t)
        return mk.joint_motion_of_tool(tip, vel, acc, tool_length_extra_m=extra)

    for t in np.linspace(0.0, 7.0, 15):
        q, qd, qdd = motion(t)
        qm, qdm, _ = motion(t - h)
        qp, qdp, _ = motion(t + h)
        np.testing.assert_allclose(qd, (qp - qm) / (2 * h), rtol=0, atol=1e-9)
        np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), rtol=0, atol=1e-8)
        # Positions agree with the closed-form inverse, and forward maps give the tool
        # motion back.
        if mode == 'tcp':
            tip, vel, acc, tilt, trate, tacc = tcp_trajectory(t)
            np.testing.assert_allclose(q, mk.joints_of_tool(tip, tilt[0], tilt[1], extra),
                                       atol=1e-15)
            want_v, want_a = np.array([*vel, *trate]), np.array([*acc, *tacc])
        else:
            tip, vel, acc = head_only_trajectory(t)
            np.testing.assert_allclose(q, mk.joints_of_tool(tip, None, None, extra), atol=1e-15)
            assert not qd[:2].any() and not qdd[:2].any()
            tilt_rates = mk.jacobian(q, extra)[3:] @ qd
            want_v = np.array([*vel, *tilt_rates])
            want_a = mk.tool_acceleration(q, qd, qdd, extra)
            np.testing.assert_allclose(want_a[:3], acc, rtol=0, atol=1e-12)
        np.testing.assert_allclose(mk.tool_velocity(q, qd, extra), want_v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(mk.tool_acceleration(q, qd, qdd, extra), want_a,
                                   rtol=0, atol=1e-12)


def test_tool_acceleration_against_finite_differences(params: MachineParams) -> None:
    """J qdd + Jdot qd: the tool's velocity differentiated along a joint motion."""
    mk = MachineKinematics(params, 'tcp')
    pose = random_poses(params, 1, 9)[0]
    q0 = np.array([0.05, -0.04, *mk.head.rod_lengths(pose)])
    qd = np.array([0.03, -0.02, 0.01, -0.015, 0.02])
    qdd = np.array([0.2, 0.1, -0.3, 0.25, 0.05])
    h = 1e-5

    def vel(t: float) -> np.ndarray:
        return mk.tool_velocity(q0 + qd * t + 0.5 * qdd * t * t, qd + qdd * t, seed=pose)

    fd = (vel(h) - vel(-h)) / (2 * h)
    np.testing.assert_allclose(mk.tool_acceleration(q0, qd, qdd, seed=pose), fd,
                               rtol=0, atol=1e-8)


def test_tcp_limits_name_the_limit(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'tcp')
    with pytest.raises(WorkspaceError, match='gantry_x'):
        mk.joints_of_tool([params.gantry_x_max_m + 0.01, 0.0, -0.5])
    with pytest.raises(WorkspaceError, match='gantry_x'):
        mk.joints_of_tool([params.gantry_x_min_m - 0.01, 0.0, -0.5])
    with pytest.raises(WorkspaceError, match='gantry_y'):
        mk.joints_of_tool([0.0, params.gantry_y_max_m + 0.01, -0.5])
    # A tilt about X puts the tip off the base_link origin in y: alpha > 0 puts it at
    # +y (T_y = (zp + Ld) sin a cos b), so the gantry moves back, alpha < 0 pushes it on.
    near_edge = [0.0, params.gantry_y_max_m - 0.01, -0.5]
    assert mk.joints_of_tool(near_edge, 0.2, 0.0)[1] < near_edge[1] - 0.05
    with pytest.raises(WorkspaceError, match='gantry_y'):
        mk.joints_of_tool(near_edge, -0.2, 0.0)
    # Likewise beta > 0 puts the tip at -x (T_x = -(zp + Ld) sin b).
    assert mk.joints_of_tool([0.0, 0.0, -0.5], 0.0, 0.2)[0] > 0.05
    with pytest.raises(WorkspaceError, match='tilt_max_rad'):
        mk.joints_of_tool([0.0, 0.0, -0.5], params.tilt_max_rad + 0.01, 0.0)
    with pytest.raises(WorkspaceError, match='tilt_max_rad'):
        mk.joints_of_tool([0.0, 0.0, -0.5], 0.0, -params.tilt_max_rad - 0.01)
    with pytest.raises(WorkspaceError, match='zp'):
        mk.joints_of_tool([0.0, 0.0, -(params.zp_max_m + params.tool_length_m + 0.01)])
    with pytest.raises(WorkspaceError, match='zp'):
        mk.joints_of_tool([0.0, 0.0, 0.1])  # above the static platform
    with pytest.raises(WorkspaceError, match='zp'):
        # The G43 length shortens the chain for the same tip.
        mk.joints_of_tool([0.0, 0.0, -(params.zp_min_m + params.tool_length_m + 0.01)],
                          tool_length_extra_m=0.02)
    with pytest.raises(WorkspaceError, match='tcp'):
        mk.joints_of_tool([0.0, 0.0, -0.5], 1.6, 0.0)
    with pytest.raises(WorkspaceError, match='gantry_x'):
        mk.joint_motion_of_tool([params.gantry_x_max_m + 0.01, 0.0, -0.5], [0, 0, 0], [0, 0, 0])
    # Unchecked, the same tool pose gives joints.
    q = mk.joints_of_tool([params.gantry_x_max_m + 0.01, 0.0, -0.5], check=False)
    assert q[0] == pytest.approx(params.gantry_x_max_m + 0.01, abs=1e-15)


def test_rod_stroke_limit_named(params: MachineParams) -> None:
    # Find a tilt/zp pair inside tilt and zp limits but outside the rod stroke.
    head = Kinematics(params)
    mk = MachineKinematics(params, 'tcp')
    bad = None
    for zp in np.linspace(params.zp_min_m, params.zp_max_m, 36):
        for b in np.linspace(-params.tilt_max_rad, params.tilt_max_rad, 21):
            why = head.workspace_violation([0.0, b, zp])
            if why is not None and 'stroke' in why:
                bad = (b, zp)
                break
        if bad is not None:
            break
    assert bad is not None
    b, zp = bad
    tip = head.pose_to_tip([0.0, b, zp])
    tip[:2] = 0.0  # the gantry takes the lateral offset
    with pytest.raises(WorkspaceError, match='stroke'):
        mk.joints_of_tool(tip, 0.0, b)
    lengths = head.rod_lengths([0.0, b, zp])
    with pytest.raises(WorkspaceError, match='stroke'):
        mk.tool_pose([0.0, 0.0, *lengths])


def test_forward_limits_named(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'tcp')
    lengths = mk.head.rod_lengths(mk.head.home_pose())
    with pytest.raises(WorkspaceError, match='gantry_y'):
        mk.tool_pose([0.0, params.gantry_y_min_m - 0.01, *lengths])
    tip, _, _ = mk.tool_pose([0.0, params.gantry_y_min_m - 0.01, *lengths], check=False)
    assert tip[1] == pytest.approx(params.gantry_y_min_m - 0.01, abs=1e-12)


def test_head_only_limits_and_tilt_mismatch(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'head_only')
    with pytest.raises(WorkspaceError, match='head_only.*alpha'):
        mk.joints_of_tool([0.0, 0.1, -0.5], 0.0, None)
    with pytest.raises(WorkspaceError, match='head_only.*beta'):
        mk.joints_of_tool([0.0, 0.0, -0.5], None, 0.1)
    with pytest.raises(WorkspaceError, match='head_only.*tilt_max_rad'):
        mk.joints_of_tool([0.5, 0.0, -0.5])
    with pytest.raises(WorkspaceError, match='head_only.*zp'):
        mk.joints_of_tool([0.0, 0.0, -0.9])
    with pytest.raises(WorkspaceError, match='head_only.*unreachable'):
        mk.joints_of_tool([0.0, 0.0, -0.1])
    with pytest.raises(WorkspaceError, match='head_only.*unreachable'):
        mk.joints_of_tool([0.0, 0.0, -(params.tool_length_m + 0.01)], tool_length_extra_m=0.02)
    with pytest.raises(WorkspaceError, match='head_only.*rate'):
        mk.joint_motion_of_tool([0.0, 0.0, -0.5], [0.0, 0.01, 0.0], [0.0, 0.0, 0.0],
                                tilt_rates=[0.0, 0.0])
    # The head's own tilt, tilt rate and acceleration are accepted.
    tip, vel, acc = head_only_trajectory(1.0)
    q, qd, qdd = mk.joint_motion_of_tool(tip, vel, acc)
    jac = mk.jacobian(q)
    rates = jac[3:] @ qd
    taccs = mk.tool_acceleration(q, qd, qdd)[3:]
    pose, _, _ = mk.head_pose_of_tool(tip)
    q2, qd2, qdd2 = mk.joint_motion_of_tool(tip, vel, acc, pose[0], pose[1], rates, taccs)
    assert np.array_equal(q2, q) and np.array_equal(qd2, qd) and np.array_equal(qdd2, qdd)


def test_bad_arguments_raise_value_error(params: MachineParams) -> None:
    mk = MachineKinematics(params, 'tcp')
    with pytest.raises(ValueError, match='tip_world'):
        mk.joints_of_tool([0.0, 0.0])
    with pytest.raises(ValueError, match='alpha'):
        mk.joints_of_tool([0.0, 0.0, -0.5], float('nan'))
    with pytest.raises(ValueError, match='tool_length_extra_m'):
        mk.joints_of_tool([0.0, 0.0, -0.5], tool_length_extra_m=float('inf'))
    with pytest.raises(ValueError, match='q'):
        mk.tool_pose([0.0, 0.0, 0.4])
    with pytest.raises(ValueError, match='tilt_rates'):
        mk.joint_motion_of_tool([0.0, 0.0, -0.5], [0, 0, 0], [0, 0, 0], tilt_rates=[0.0])

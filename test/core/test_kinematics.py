"""Kinematics against closed forms, round trips and central finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core import Kinematics, MachineParams, WorkspaceError

H = 1e-6


def fd_jacobian(fn, x: np.ndarray, h: float = H) -> np.ndarray:
    """Central-difference Jacobian of fn at x."""
    cols = [(fn(x + h * e) - fn(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    return np.array(cols).T


@pytest.fixture()
def kin(params: MachineParams) -> Kinematics:
    return Kinematics(params)


def test_closed_form_at_zero_tilt(kin: Kinematics, params: MachineParams) -> None:
    for zp in np.linspace(params.zp_min_m, params.zp_max_m, 7):
        lengths = kin.rod_lengths([0.0, 0.0, zp])
        expected = math.sqrt((params.r1_m - params.r2_m) ** 2 + zp ** 2)
        np.testing.assert_allclose(lengths, expected, rtol=0, atol=1e-15)


def test_pure_extension_moves_all_rods_equally(kin: Kinematics) -> None:
    j = kin.rod_jacobian([0.0, 0.0, 0.4])
    assert j[0, 2] == pytest.approx(j[1, 2], abs=1e-15)
    assert j[1, 2] == pytest.approx(j[2, 2], abs=1e-15)
    delta = kin.rod_lengths([0.0, 0.0, 0.41]) - kin.rod_lengths([0.0, 0.0, 0.40])
    assert np.ptp(delta) < 1e-15


def test_joint_positions_match_design(kin: Kinematics, params: MachineParams) -> None:
    # B2 = (0, R1, 0): the paper's (0, R2, 0) is a typo (docs/conventions.md).
    base = np.array(kin.kernel.base)
    np.testing.assert_allclose(base[1], [0.0, params.r1_m], atol=1e-15)
    np.testing.assert_allclose(base[0], [-math.sqrt(3) / 2 * params.r1_m, -params.r1_m / 2])
    np.testing.assert_allclose(base[2], [math.sqrt(3) / 2 * params.r1_m, -params.r1_m / 2])


def test_tip_formula(kin: Kinematics, params: MachineParams) -> None:
    a, b, zp = 0.2, -0.1, 0.4
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    expected = -(zp + params.tool_length_m) * (rx @ ry)[:, 2]
    np.testing.assert_allclose(kin.pose_to_tip([a, b, zp]), expected, atol=1e-15)
    np.testing.assert_allclose(kin.pose_to_tip([0, 0, params.home_zp_m]),
                               [0, 0, -(params.home_zp_m + params.tool_length_m)], atol=1e-15)


def test_rod_lengths_match_independent_geometry(kin: Kinematics, params: MachineParams,
                                                grid: list[np.ndarray]) -> None:
    th = np.radians([210.0, 90.0, 330.0])
    for a, b, zp in grid[::7]:
        rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
        rot = rx @ ry
        centre = -zp * rot[:, 2]
        circle = [np.array([math.cos(t), math.sin(t), 0.0]) for t in th]
        expected = [np.linalg.norm(centre + rot @ (params.r2_m * c) - params.r1_m * c)
                    for c in circle]
        np.testing.assert_allclose(kin.rod_lengths([a, b, zp]), expected, rtol=0, atol=1e-14)


def test_fk_ik_round_trips(kin: Kinematics, grid: list[np.ndarray]) -> None:
    home = kin.home_pose()
    for pose in grid:
        lengths = kin.rod_lengths(pose)
        back = kin.pose_from_rod_lengths(lengths, seed=home)
        np.testing.assert_allclose(back, pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin.rod_lengths(back), lengths, rtol=0, atol=1e-9)


def test_fk_warm_start_follows_a_motion(kin: Kinematics) -> None:
    for t in np.linspace(0.0, 1.0, 50):
        pose = np.array([0.2 * math.sin(3 * t), 0.15 * math.cos(2 * t), 0.35 + 0.05 * t])
        np.testing.assert_allclose(kin.pose_from_rod_lengths(kin.rod_lengths(pose)), pose,
                                   atol=1e-9)


def test_tip_pose_round_trips(kin: Kinematics, grid: list[np.ndarray]) -> None:
    for pose in grid:
        tip = kin.pose_to_tip(pose)
        np.testing.assert_allclose(kin.tip_to_pose(tip), pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(kin.pose_to_tip(kin.tip_to_pose(tip)), tip, atol=1e-12)


def test_jacobians_against_finite_differences(kin: Kinematics, grid: list[np.ndarray]) -> None:
    for pose in grid:
        np.testing.assert_allclose(kin.rod_jacobian(pose), fd_jacobian(kin.rod_lengths, pose),
                                   atol=1e-8)
        np.testing.assert_allclose(kin.tip_jacobian(pose), fd_jacobian(kin.pose_to_tip, pose),
                                   atol=1e-8)


def test_rod_and_pose_motion_against_finite_differences(kin: Kinematics) -> None:
    """Rates and accelerations from tip motion, against differences along a known path."""
    x0 = np.array([0.1, -0.12, 0.38])
    v, acc = np.array([0.4, -0.3, 0.2]), np.array([1.0, 0.5, -2.0])
    h = 1e-4

    def pose_at(t: float) -> np.ndarray:
        return x0 + v * t + 0.5 * acc * t * t

    def fd(fn):
        return ((fn(pose_at(h)) - fn(pose_at(-h))) / (2 * h),
                (fn(pose_at(h)) - 2 * fn(pose_at(0.0)) + fn(pose_at(-h))) / (h * h))

    tip_v, tip_a = fd(kin.pose_to_tip)
    pose, rate, pacc = kin.pose_motion_from_tip(kin.pose_to_tip(x0), tip_v, tip_a)
    np.testing.assert_allclose(pose, x0, atol=1e-12)
    np.testing.assert_allclose(rate, v, atol=1e-7)
    np.testing.assert_allclose(pacc, acc, atol=1e-5)
    rod_v, rod_a = fd(kin.rod_lengths)
    lengths, rates, raccs = kin.rod_motion(x0, v, acc)
    np.testing.assert_allclose(lengths, kin.rod_lengths(x0), atol=1e-15)
    np.testing.assert_allclose(rates, rod_v, atol=1e-7)
    np.testing.assert_allclose(raccs, rod_a, atol=1e-5)
    _, r2, a2 = kin.rod_motion_from_tip(kin.pose_to_tip(x0), tip_v, tip_a)
    np.testing.assert_allclose(r2, rod_v, atol=1e-7)
    np.testing.assert_allclose(a2, rod_a, atol=1e-5)


def test_workspace_checks(kin: Kinematics, params: MachineParams) -> None:
    assert kin.workspace_violation(kin.home_pose()) is None
    assert 'alpha' in kin.workspace_violation([0.6, 0.0, 0.35])
    assert 'beta' in kin.workspace_violation([0.0, -0.6, 0.35])
    assert 'zp' in kin.workspace_violation([0.0, 0.0, 0.6])
    with pytest.raises(WorkspaceError, match='zp = 0.1'):
        kin.check_pose([0.0, 0.0, 0.1])
    short = Kinematics(MachineParams(rod_length_max_m=0.45))
    with pytest.raises(WorkspaceError, match=r'rod 1 length 0.49\d* m outside stroke'):
        short.check_pose([0.3, 0.0, 0.42])
    with pytest.raises(WorkspaceError, match='rod 1 length'):
        short.rod_lengths([0.3, 0.0, 0.42], check=True)


def test_unreachable_tip_is_refused(kin: Kinematics) -> None:
    with pytest.raises(WorkspaceError, match='within the tool length'):
        kin.tip_to_pose([0.0, 0.0, -0.1])
    with pytest.raises(WorkspaceError, match='outside the workspace'):
        kin.tip_to_pose([0.0, 0.0, -1.5])
    with pytest.raises(WorkspaceError, match='not below the static platform'):
        kin.tip_to_pose([0.0, 0.0, 0.5], check=False)
    with pytest.raises(WorkspaceError, match='alpha'):
        kin.rod_motion_from_tip([0.0, 0.5, -0.4], [0, 0, 0], [0, 0, 0])


def test_fk_errors(kin: Kinematics) -> None:
    with pytest.raises(WorkspaceError, match='rod 1 length 0.1 m outside stroke'):
        kin.pose_from_rod_lengths([0.1, 0.35, 0.35])
    with pytest.raises(WorkspaceError, match='no convergence in 1 iterations'):
        kin.pose_from_rod_lengths(kin.rod_lengths([0.3, -0.3, 0.4]), seed=kin.home_pose(),
                                  max_iter=1)
    with pytest.raises(WorkspaceError, match='outside the workspace'):
        kin.pose_from_rod_lengths(kin.rod_lengths([0.0, 0.0, 0.58]))


@pytest.mark.parametrize('bad', [[0.0, 0.0], [0.0, math.nan, 0.3], 'abc', [[0.0, 0.0, 0.3]]])
def test_bad_input_names_argument(kin: Kinematics, bad: object) -> None:
    with pytest.raises(ValueError, match='pose'):
        kin.rod_lengths(bad)
    with pytest.raises(ValueError, match='tip'):
        kin.tip_to_pose(bad)
    with pytest.raises(ValueError, match='lengths'):
        kin.pose_from_rod_lengths(bad)
    with pytest.raises(ValueError, match='tip_velocity'):
        kin.pose_motion_from_tip([0.0, 0.0, -0.5], bad, [0.0, 0.0, 0.0])


def test_plain_float_ik_equals_the_array_api(kin: Kinematics) -> None:
    tip, vel, acc = (0.03, -0.08, -0.52), (0.05, 0.02, -0.01), (0.3, -0.1, 0.2)
    lengths, rates, accels = kin.rod_motion_from_tip_values(tip, vel, acc)
    pose, prate, pacc = kin.pose_motion_from_tip(tip, vel, acc)
    ref = kin.rod_motion(pose, prate, pacc)
    assert [list(lengths), list(rates), list(accels)] == [a.tolist() for a in ref]
    with pytest.raises(WorkspaceError, match='not below the static platform'):
        kin.rod_motion_from_tip_values((0.0, 0.0, 0.9), vel, acc)
    with pytest.raises(WorkspaceError, match='outside the workspace'):
        kin.rod_motion_from_tip_values((0.0, 0.5, -0.4), vel, acc)

"""Offline bag analysis: metrics against synthetic bags with known answers, figures, compare."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from rosbags.typesys import Stores, get_typestore

from engraver_ros.analysis import (
    RunData,
    analysis_dir,
    analyze_bag,
    analyze_run,
    compare_bags,
    fault_report,
    format_metrics,
    load_run,
    run_metrics,
    time_inside,
)
from engraver_ros.bag import BagError, BagWriter
from engraver_ros.cli import main

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
RATE_HZ = 200.0
DT = 1.0 / RATE_HZ
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'

# decaying sine along x: e(t) = A exp(-t / tau) sin(w t)
A_M, TAU_S, W_RAD_S = 0.02, 0.5, 2 * math.pi * 2.0
# disturbance run: a pulse on [T1, T2), an error bump of half a sine over BUMP_S from T1
T1_S, T2_S, BUMP_S = 1.0, 1.2, 0.6
BASE_X_M, BUMP_Y_M, BUMP_Z_M = 2e-4, 5e-3, -2e-3
RISE_N, DROP_N = 92.77, -180.97


def stamp(k: int) -> tuple[int, object]:
    """The k-th sample's stamp [ns] and its builtin_interfaces/Time."""
    ns = round(k * 1e9 / RATE_HZ)
    return ns, T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def vector(v: np.ndarray) -> object:
    return T['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def header(k: int, frame: str = 'base_link') -> object:
    return T['std_msgs/msg/Header'](stamp=stamp(k)[1], frame_id=frame)


def joint_state(k: int, position: np.ndarray, effort: np.ndarray,
                velocity: np.ndarray | None = None) -> object:
    return T['sensor_msgs/msg/JointState'](
        header=header(k), name=['rod_1', 'rod_2', 'rod_3'],
        position=np.asarray(position, float),
        velocity=np.zeros(0) if velocity is None else np.asarray(velocity, float),
        effort=np.asarray(effort, float))


def reference(k: int, tip: np.ndarray) -> object:
    transform = T['geometry_msgs/msg/Transform'](
        translation=vector(tip), rotation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0,
                                                                            z=0.0, w=1.0))
    twist = T['geometry_msgs/msg/Twist'](linear=vector(np.zeros(3)), angular=vector(np.zeros(3)))
    point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[transform], velocities=[twist], accelerations=[twist],
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    return T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
        header=header(k), joint_names=['tool_tip'], points=[point])


def wrench(k: int, force: np.ndarray) -> object:
    return T['geometry_msgs/msg/WrenchStamped'](
        header=header(k, 'tool_tip'),
        wrench=T['geometry_msgs/msg/Wrench'](force=vector(force), torque=vector(np.zeros(3))))


def node_status(node: str, values: dict[str, str], level: int = 0,
                message: str = 'ok') -> object:
    kv = [T['diagnostic_msgs/msg/KeyValue'](key=a, value=b) for a, b in values.items()]
    return T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=f'engraver_ros: /{node}', message=message, hardware_id=node,
        values=kv)


def plant_status(k: int, values: dict[str, str]) -> object:
    return T['diagnostic_msgs/msg/DiagnosticArray'](
        header=header(k), status=[node_status('plant_simulator', values)])


def write_bag(path: Path, steps: list[int], ref: np.ndarray, tip: np.ndarray,
              forces: np.ndarray, push: np.ndarray | None = None, *,
              law: str = 'computed_torque', scenario: str = 'synthetic',
              skip: tuple[str, ...] = (), diagnostics: dict[str, str] | None = None,
              no_command: frozenset[int] = frozenset(),
              statuses: list[object] | None = None,
              extra: dict[int, list[tuple[str, object]]] | None = None,
              received: bool = True, wire_lost: frozenset[int] = frozenset()) -> Path:
    """A bag of the run topics at samples ``steps`` (rows of the arrays), like the graph's.

    As the plant does, the state of step k carries in its effort the forces applied over
    the period before it: the latest command before k (zero before the first). ``extra``:
    messages written after the step's own, by step; ``statuses``: /diagnostics statuses
    written at the end. Every command is also in /rod_forces/received (the plant's copy)
    if ``received``; ``wire_lost``: steps whose command only the plant's copy holds.
    """
    writer = BagWriter(path, custom_data={'law': law, 'scenario': scenario, 'seed': '3',
                                          'rate_hz': str(RATE_HZ), 'mode': 'lockstep'})

    def put(topic: str, msg: object, ns: int, k: int = -1) -> None:
        msgtype = type(msg).__msgtype__  # type: ignore[attr-defined]
        raw = bytes(TS.serialize_cdr(msg, msgtype))
        if topic not in skip and (topic != '/rod_forces/command' or k not in wire_lost):
            writer.write(topic, msgtype, ns, raw)
        if topic == '/rod_forces/command' and received:
            writer.write('/rod_forces/received', msgtype, ns, raw)

    applied = np.zeros(3)
    for row, k in enumerate(steps):
        ns = stamp(k)[0]
        put('/tip/reference', reference(k, ref[row]), ns)
        put('/joint_states', joint_state(k, [0.4, 0.41, 0.42], applied, [0.0] * 3), ns)
        if k not in no_command:
            put('/rod_forces/command', joint_state(k, [], forces[row]), ns, k)
            applied = forces[row]
        put('/tip/state', T['geometry_msgs/msg/PointStamped'](
            header=header(k), point=T['geometry_msgs/msg/Point'](
                x=float(tip[row, 0]), y=float(tip[row, 1]), z=float(tip[row, 2]))), ns)
        if push is not None:
            put('/disturbance/applied', wrench(k, push[row]), ns)
        for topic, msg in (extra or {}).get(k, []):
            put(topic, msg, ns)
    if diagnostics is not None:
        put('/diagnostics', plant_status(steps[-1], diagnostics), stamp(steps[-1])[0])
    if statuses:
        put('/diagnostics', T['diagnostic_msgs/msg/DiagnosticArray'](
            header=header(steps[-1]), status=statuses), stamp(steps[-1])[0])
    writer.close()
    return path


def times(n: int) -> np.ndarray:
    return np.array([stamp(k)[0] for k in range(n)], dtype=float) / 1e9


def line_reference(t: np.ndarray) -> np.ndarray:
    """A line at 20 mm/s along x at the home depth [m]."""
    return np.column_stack([0.02 * t, np.zeros_like(t), np.full_like(t, -0.5)])


def sine_run(tmp: Path, name: str = 'sine', law: str = 'computed_torque',
             **kwargs: object) -> Path:
    """4 s: error A e^(-t/tau) sin(w t) along x; ramps and a step in the forces."""
    t = times(800)
    error = np.zeros((t.size, 3))
    error[:, 0] = A_M * np.exp(-t / TAU_S) * np.sin(W_RAD_S * t)
    ref = line_reference(t)
    forces = np.column_stack([100.0 + 500.0 * t, -200.0 - 1500.0 * t,
                              np.where(t >= 2.5, 60.0, 50.0)])
    return write_bag(tmp / name, list(range(t.size)), ref, ref - error, forces,
                     push=np.zeros((t.size, 3)), law=law, **kwargs)  # type: ignore[arg-type]


def bump(t: np.ndarray) -> np.ndarray:
    s = t - T1_S
    return np.where((s >= 0) & (s < BUMP_S), np.sin(np.pi * np.clip(s, 0, BUMP_S) / BUMP_S), 0.0)


def pulse_run(tmp: Path, name: str = 'pulse') -> Path:
    """3 s: a 1 kN push along y on [T1, T2); error and forces bump by half a sine."""
    t = times(600)
    g = bump(t)
    error = np.column_stack([np.full_like(t, BASE_X_M), BUMP_Y_M * g, BUMP_Z_M * g])
    forces = np.column_stack([300.0 + RISE_N * g, 300.0 + DROP_N * g, np.full_like(t, 300.0)])
    push = np.zeros((t.size, 3))
    push[(t >= T1_S - 1e-12) & (t < T2_S - 1e-12), 1] = 1000.0
    ref = line_reference(t)
    return write_bag(tmp / name, list(range(t.size)), ref, ref - error, forces, push=push,
                     scenario='experiment_1kN',
                     diagnostics={'latency_p50_ms': '0.2500', 'latency_p99_ms': '0.9000',
                                  'latency_max_ms': '1.5000', 'periods': '0.0000',
                                  'real_time_factor': '0.500'})


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp('analysis')
    return {'sine': sine_run(tmp), 'pulse': pulse_run(tmp),
            'pd': sine_run(tmp, 'sine_pd', law='pd')}


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2)))


# -- metrics -------------------------------------------------------------------------------

def test_decaying_sine_error_statistics(bags: dict[str, Path]) -> None:
    run = load_run(bags['sine'])
    m = analyze_run(run)
    t = times(800)
    assert run.time_s.tolist() == t.tolist()
    ex = A_M * np.exp(-t / TAU_S) * np.sin(W_RAD_S * t)
    np.testing.assert_allclose(run.tip_error[:, 0], ex, atol=1e-15)
    settle = 0.5 * t[-1]  # a run shorter than 6 s: half of it
    assert m['settle_s'] == pytest.approx(settle)
    late = t >= settle
    x, norm = m['tip_error']['x'], m['tip_error']['norm']
    assert x['max_m'] == pytest.approx(ex.max(), abs=1e-15)
    assert x['min_m'] == pytest.approx(ex.min(), abs=1e-15)
    assert x['rms_m'] == pytest.approx(rms(ex), abs=1e-15)
    assert x['settled_max_m'] == pytest.approx(ex[late].max(), abs=1e-15)
    assert x['settled_rms_m'] == pytest.approx(rms(ex[late]), abs=1e-15)
    assert norm['max_m'] == pytest.approx(np.abs(ex).max(), abs=1e-15)
    assert norm['min_m'] == pytest.approx(0.0, abs=1e-15)
    assert norm['rms_m'] == pytest.approx(rms(ex), abs=1e-15)
    # closed form: the first maximum of the decaying sine, within one sample's change
    t_peak = math.atan(W_RAD_S * TAU_S) / W_RAD_S
    assert x['max_m'] == pytest.approx(A_M * math.exp(-t_peak / TAU_S) * math.sin(
        W_RAD_S * t_peak), rel=1e-3)
    for axis in 'yz':
        assert m['tip_error'][axis] == pytest.approx(dict.fromkeys(x, 0.0), abs=1e-15)
    assert m['disturbance'] is None  # /disturbance/applied is there, but all zero
    assert (m['law'], m['scenario'], m['rate_hz'], m['samples']) == (
        'computed_torque', 'synthetic', RATE_HZ, 800)


def test_convergence_time_is_the_last_exit_from_the_band(bags: dict[str, Path]) -> None:
    m = analyze_run(load_run(bags['sine']), band_m=1e-3)
    fine = np.arange(0.0, 4.0, 1e-6)
    outside = np.abs(A_M * np.exp(-fine / TAU_S) * np.sin(W_RAD_S * fine)) > 1e-3
    last_out = float(fine[np.flatnonzero(outside)[-1]])
    assert last_out < m['convergence_time_s'] <= last_out + DT + 1e-9
    # a wider band converges earlier; a band nothing stays in never converges
    wide = analyze_run(load_run(bags['sine']), band_m=5e-3)['convergence_time_s']
    assert wide < m['convergence_time_s']
    assert analyze_run(load_run(bags['pulse']), band_m=1e-4)['convergence_time_s'] is None


def test_force_range_and_peak_rate(bags: dict[str, Path]) -> None:
    m = analyze_run(load_run(bags['sine']))
    t_end = times(800)[-1]
    f = m['rod_forces']
    assert f['rod_1']['min_n'] == pytest.approx(100.0)
    assert f['rod_1']['max_n'] == pytest.approx(100.0 + 500.0 * t_end)
    assert f['rod_1']['peak_rate_n_s'] == pytest.approx(500.0, rel=1e-9)
    assert f['rod_2']['min_n'] == pytest.approx(-200.0 - 1500.0 * t_end)
    assert f['rod_2']['peak_rate_n_s'] == pytest.approx(1500.0, rel=1e-9)
    # the 10 N step at 2.5 s over one 5 ms period: 2000 N/s, the largest
    assert f['rod_3']['peak_rate_n_s'] == pytest.approx(10.0 / DT, rel=1e-9)
    assert f['rod_3']['peak_rate_time_s'] == pytest.approx(2.5)
    assert m['settle_s'] < 2.5  # the default window (half this 4 s run) holds the step
    assert f['all'] == pytest.approx({'min_n': -200.0 - 1500.0 * t_end,
                                      'max_n': 100.0 + 500.0 * t_end,
                                      'peak_rate_n_s': 2000.0, 'peak_rate_time_s': 2.5,
                                      'settled_min_n': -200.0 - 1500.0 * t_end,
                                      'settled_max_n': 100.0 + 500.0 * t_end,
                                      'settled_peak_rate_n_s': 2000.0})
    # from 3 s on, after the step: the ramps' extremes at the end, rod 2's 1500 N/s
    late = analyze_run(load_run(bags['sine']), settle_s=3.0)['rod_forces']['all']
    assert (late['settled_min_n'], late['settled_max_n']) == (f['all']['min_n'],
                                                              f['all']['max_n'])
    assert late['settled_peak_rate_n_s'] == pytest.approx(1500.0, rel=1e-9)
    never = analyze_run(load_run(bags['sine']), settle_s=10.0)['rod_forces']['all']
    assert never['settled_min_n'] is None and never['settled_peak_rate_n_s'] is None
    legacy = run_metrics(bags['sine'])  # bringup's summary: the same figures
    assert legacy['rod_force_min_n'] == f['all']['min_n']
    assert legacy['tip_error_max_m'] == m['tip_error']['norm']['max_m']
    assert legacy['settled_tip_error_rms_m'] == m['tip_error']['norm']['settled_rms_m']


def test_pulse_disturbance_deviation_ranges_forces_and_recovery(bags: dict[str, Path]) -> None:
    m = analyze_run(load_run(bags['pulse']))
    d = m['disturbance']
    assert d['pulses'] == 1
    assert d['intervals_s'] == [pytest.approx([T1_S, T2_S])]
    assert (d['start_s'], d['end_s'], d['peak_force_n']) == pytest.approx((T1_S, T2_S, 1000.0))
    assert not d['lasts_to_end']
    amp = math.hypot(BUMP_Y_M, BUMP_Z_M)
    # the bump's top (t = T1 + BUMP_S / 2 = 1.3 s) is a sample
    assert d['peak_deviation_m'] == pytest.approx(math.hypot(BASE_X_M, amp), rel=1e-12)
    assert d['peak_deviation_time_s'] == pytest.approx(T1_S + BUMP_S / 2)
    assert d['peak_change_m'] == pytest.approx(amp, rel=1e-12)
    assert d['before_error_norm_m'] == pytest.approx(BASE_X_M, rel=1e-9)
    # during [T1, T2): y rises 0 .. B sin(pi (T2 - T1 - dt) / BUMP_S); after: up to B, back to 0
    top_during = math.sin(math.pi * (T2_S - T1_S - DT) / BUMP_S)
    assert d['error_during']['y'] == pytest.approx(
        {'min_m': 0.0, 'max_m': BUMP_Y_M * top_during}, abs=1e-12)
    assert d['error_during']['z'] == pytest.approx(
        {'min_m': BUMP_Z_M * top_during, 'max_m': 0.0}, abs=1e-12)
    assert d['error_after']['y'] == pytest.approx({'min_m': 0.0, 'max_m': BUMP_Y_M}, abs=1e-12)
    assert d['error_after']['x'] == pytest.approx({'min_m': BASE_X_M, 'max_m': BASE_X_M},
                                                  abs=1e-12)
    # the paper's rod force change: -180.97 N .. +92.77 N
    change = d['rod_force_change']
    assert change['all'] == pytest.approx({'min_n': DROP_N, 'max_n': RISE_N}, abs=1e-9)
    assert change['rod_1'] == pytest.approx({'min_n': 0.0, 'max_n': RISE_N}, abs=1e-9)
    assert change['rod_3'] == pytest.approx({'min_n': 0.0, 'max_n': 0.0}, abs=1e-9)
    # recovery: |e| <= BASE + band once sin(pi s / BUMP_S) <= sqrt((BASE + band)^2 - BASE^2)/amp
    level = BASE_X_M + 1e-3
    s_back = BUMP_S - BUMP_S / math.pi * math.asin(math.sqrt(level ** 2 - BASE_X_M ** 2) / amp)
    expected = T1_S + s_back - T2_S
    assert d['recovery_level_m'] == pytest.approx(level)
    assert expected <= d['recovery_time_s'] < expected + DT
    assert d['recovery_time_s'] == pytest.approx(math.ceil((T1_S + s_back) / DT) * DT - T2_S)


def test_rod_rates_are_the_lengths_change_over_each_interval() -> None:
    """Rod 1 extends at 0.05 m/s, then at 0.2 m/s from 2 s; rod 2 retracts at 0.1 m/s;
    rod 3 holds: the peaks, their times and the settled peaks are those rates."""
    t = np.arange(400) * 0.01
    lengths = np.column_stack([0.4 + 0.05 * t + np.where(t > 2.0, 0.15 * (t - 2.0), 0.0),
                               0.5 - 0.1 * t, np.full_like(t, 0.45)])
    run = RunData(time_s=t, tip_reference=np.zeros((400, 3)), tip=np.zeros((400, 3)),
                  rod_forces=np.zeros((400, 3)), rod_lengths=lengths,
                  custom_data={'rate_hz': '100'}, state_stamps_ns=np.arange(400) * 10_000_000)
    r = analyze_run(run, settle_s=1.0)['rod_rates']
    assert r['rod_1']['peak_m_s'] == pytest.approx(0.2, rel=1e-9)
    assert r['rod_1']['peak_time_s'] > 2.0
    assert r['rod_2'] == pytest.approx({'peak_m_s': 0.1, 'peak_time_s': r['rod_2']['peak_time_s'],
                                        'settled_peak_m_s': 0.1}, rel=1e-9)
    assert r['rod_3']['peak_m_s'] == 0.0
    assert r['all']['peak_m_s'] == r['rod_1']['peak_m_s']
    assert r['all']['peak_time_s'] == r['rod_1']['peak_time_s']
    # rod 1 before its change only: 0.05 m/s, rod 2's 0.1 the larger
    early = analyze_run(dataclasses.replace(run, time_s=t[:150], tip_reference=np.zeros(
        (150, 3)), tip=np.zeros((150, 3)), rod_forces=np.zeros((150, 3)),
        rod_lengths=lengths[:150]), settle_s=1.0)['rod_rates']
    assert early['rod_1']['settled_peak_m_s'] == pytest.approx(0.05, rel=1e-9)
    assert early['all']['settled_peak_m_s'] == pytest.approx(0.1, rel=1e-9)
    assert analyze_run(run, settle_s=10.0)['rod_rates']['all']['settled_peak_m_s'] is None


def test_two_pulses_recovery_counts_from_the_end_of_the_last() -> None:
    t = np.arange(400) * 0.01
    push = np.zeros((400, 3))
    push[50:60, 0] = 100.0   # [0.5, 0.6)
    push[150:155, 0] = 200.0  # [1.5, 1.55)
    error = np.zeros((400, 3))
    error[150:200, 0] = 0.004  # 4 mm until 2.0 s
    run = RunData(time_s=t, tip_reference=error, tip=np.zeros((400, 3)),
                  rod_forces=np.zeros((400, 3)), rod_lengths=np.zeros((400, 3)),
                  custom_data={'rate_hz': '100'}, disturbance_force=push,
                  state_stamps_ns=np.arange(400) * 10_000_000)
    d = analyze_run(run)['disturbance']
    assert d['pulses'] == 2
    assert d['intervals_s'] == [pytest.approx([0.5, 0.6]), pytest.approx([1.5, 1.55])]
    assert d['recovery_time_s'] == pytest.approx(2.0 - 1.55)
    assert d['error_during']['x'] == pytest.approx({'min_m': 0.0, 'max_m': 0.004})
    assert d['error_after']['x'] == pytest.approx({'min_m': 0.0, 'max_m': 0.004})
    # a push to the end of the run: no "after", no recovery
    push[300:, 1] = 1.0
    d = analyze_run(dataclasses.replace(run, disturbance_force=push))['disturbance']
    assert d['lasts_to_end'] and d['recovery_time_s'] is None and d['error_after']['x'] is None


def test_time_inside() -> None:
    t = np.arange(5.0)
    assert time_inside(t, np.array([3, 2, 0, 0, 0.0]), 1.0) == 2.0
    assert time_inside(t, np.array([0, 2, 0, 0, 0.0]), 1.0, start=2) == 2.0
    assert time_inside(t, np.zeros(5), 1.0) == 0.0
    assert time_inside(t, np.array([0, 0, 0, 0, 2.0]), 1.0) is None


def test_loop_timing_gaps_and_plant_latency(tmp_path: Path, bags: dict[str, Path]) -> None:
    m = analyze_run(load_run(bags['pulse']))
    timing = m['timing']
    assert timing['period_mean_s'] == pytest.approx(DT, rel=1e-12)
    assert timing['period_jitter_s'] == pytest.approx(0.0, abs=1e-15)
    assert (timing['missing_samples'], timing['gaps'], timing['out_of_order']) == (0, 0, 0)
    # lockstep (no wall-clock periods): the latencies, not the realtime period figures
    assert timing['plant'] == {'latency_p50_ms': 0.25, 'latency_p99_ms': 0.9,
                               'latency_max_ms': 1.5, 'real_time_factor': 0.5}
    # samples 100..102 and 300 missing from every stream: 4 missing in 2 gaps
    steps = [k for k in range(400) if not 100 <= k <= 102 and k != 300]
    t = np.array([stamp(k)[0] for k in steps]) / 1e9
    ref = line_reference(t)
    gappy = write_bag(tmp_path / 'gappy', steps, ref, ref, np.zeros((t.size, 3)))
    timing = analyze_run(load_run(gappy))['timing']
    assert (timing['missing_samples'], timing['gaps']) == (4, 2)
    assert timing['period_max_s'] == pytest.approx(4 * DT)
    assert timing['period_mean_s'] == pytest.approx(399 * DT / (len(steps) - 1))
    assert timing['period_jitter_s'] > 0
    assert timing['plant'] == {}


def test_missed_commands_are_held_and_rates_use_the_command_stamps(tmp_path: Path) -> None:
    """Realtime runs miss commands: a sample holds the latest; dF/dt spans the real interval."""
    t = times(100)
    ref = line_reference(t)
    forces = np.column_stack([100.0 * t, -300.0 * t, np.full_like(t, 7.0)])
    bag = write_bag(tmp_path / 'held', list(range(100)), ref, ref, forces,
                    no_command=frozenset({0, 1, 40, 41, 42}))
    run = load_run(bag)
    assert run.time_s[0] == pytest.approx(2 * DT)  # from the first command on
    assert run.held_commands == 3 and run.time_s.size == 98
    np.testing.assert_array_equal(run.rod_forces[38:41], [forces[39]] * 3)  # t_40..t_42
    m = analyze_run(run)
    assert m['rod_forces']['rod_1']['peak_rate_n_s'] == pytest.approx(100.0, rel=1e-9)
    assert m['rod_forces']['all']['peak_rate_n_s'] == pytest.approx(300.0, rel=1e-9)
    assert m['rod_forces']['rod_2']['min_n'] == pytest.approx(-300.0 * t[-1])
    assert (m['timing']['held_commands'], m['timing']['unaligned_samples']) == (3, 2)
    # the states before the first command are not samples, but they are states (what
    # bringup checks against the plant's steps)
    assert (run_metrics(bag)['samples'], run_metrics(bag)['states']) == (98, 100)


def check_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert imread(path).shape[:2] == (600, 1000)


def test_analyze_writes_metrics_and_figures_beside_the_bag(bags: dict[str, Path]) -> None:
    result = analyze_bag(bags['pulse'])
    out = analysis_dir(bags['pulse'])
    assert result.out_dir == out == bags['pulse'].parent / 'pulse.analysis'
    assert [f.name for f in result.files] == ['metrics.json', 'tip_error.png',
                                              'rod_forces.png', 'tip_path.png']
    assert json.loads((out / 'metrics.json').read_text()) == json.loads(json.dumps(
        result.metrics))
    for png in result.files[1:]:
        check_png(png)
    assert sorted(p.name for p in bags['pulse'].iterdir()) == ['metadata.yaml', 'pulse.mcap']
    text = format_metrics(result.metrics)
    assert 'experiment_1kN' in text and '-180.97 .. +92.77 N' in text


def test_compare_one_row_per_bag(tmp_path: Path, bags: dict[str, Path]) -> None:
    paths = [bags['sine'], bags['pd'], bags['pulse']]
    result = compare_bags(paths)
    assert result.out_dir == bags['sine'].parent
    assert [f.name for f in result.files] == ['compare.md', 'compare.csv',
                                              'compare_error_norm.png', 'compare_rod_forces.png']
    assert [r['bag'] for r in result.rows] == ['sine', 'sine_pd', 'pulse']
    assert [r['law'] for r in result.rows] == ['computed_torque', 'pd', 'computed_torque']
    with (result.out_dir / 'compare.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert [r['bag'] for r in rows] == ['sine', 'sine_pd', 'pulse']
    assert float(rows[2]['disturbance_force_change_min_n']) == pytest.approx(DROP_N)
    assert rows[0]['recovery_time_s'] == ''
    md = (result.out_dir / 'compare.md').read_text().splitlines()
    table = [line for line in md if line.startswith('|')]
    assert len(table) == 2 + 3 and all(line.count('|') == table[0].count('|') for line in table)
    for png in result.files[2:]:
        check_png(png)
    other = compare_bags(paths[:2], out_dir=tmp_path / 'cmp', figures=False)
    assert len(other.rows) == 2 and (tmp_path / 'cmp' / 'compare.csv').is_file()


# -- errors and the command ----------------------------------------------------------------

def test_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='does not exist'):
        load_run(tmp_path / 'missing')
    t = times(20)
    ref = line_reference(t)
    no_tip = write_bag(tmp_path / 'no_tip', list(range(20)), ref, ref, np.zeros((20, 3)),
                       skip=('/tip/state',))
    with pytest.raises(BagError, match='no topic /tip/state'):
        load_run(no_tip)
    empty = BagWriter(tmp_path / 'empty')
    empty.close()
    with pytest.raises(BagError, match='is empty'):
        load_run(tmp_path / 'empty')
    with pytest.raises(ValueError, match='band_m'):
        analyze_run(load_run(sine_run(tmp_path)), band_m=0.0)
    with pytest.raises(ValueError, match='settle_s'):
        analyze_bag(tmp_path / 'sine', settle_s=-1.0)


def test_cli_analyze_and_compare(tmp_path: Path, bags: dict[str, Path],
                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['analyze', str(bags['sine']), '--out', str(tmp_path / 'a'), '--band-m',
                 '0.002', '--settle-s', '1']) == 0
    out = capsys.readouterr().out
    assert 'tip error [mm]' in out and 'convergence' in out
    metrics = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert (metrics['band_m'], metrics['settle_s']) == (0.002, 1.0)
    assert main(['compare', str(bags['sine']), str(bags['pd']), '--out',
                 str(tmp_path / 'c')]) == 0
    assert capsys.readouterr().out.count('| sine') == 2
    assert (tmp_path / 'c' / 'compare.md').is_file()
    assert main(['analyze', '--bench', str(bags['sine'])]) == 0
    assert 'read + metrics' in capsys.readouterr().out


@pytest.mark.parametrize('argv, message', [
    (['analyze', '{tmp}/missing'], 'does not exist'),
    (['analyze', '{tmp}/no_tip'], 'no topic /tip/state'),
    (['analyze', '{sine}', '--band-m', '-1'], 'band_m'),
    (['compare', '{sine}', '{tmp}/missing'], 'does not exist'),
])
def test_cli_errors_are_one_line_exit_2(tmp_path: Path, bags: dict[str, Path],
                                        capsys: pytest.CaptureFixture[str], argv: list[str],
                                        message: str) -> None:
    t = times(10)
    write_bag(tmp_path / 'no_tip', list(range(10)), line_reference(t), line_reference(t),
              np.zeros((10, 3)), skip=('/tip/state',))
    args = [a.format(tmp=tmp_path, sine=bags['sine']) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith('engraver: error: ') and message in err
    assert err.count('\n') == 1


# -- rejected messages, injected commands, fault counters ------------------------------------

def command(k: int, effort: list[float], names: tuple[str, ...] = ('rod_1', 'rod_2', 'rod_3'),
            ns: int | None = None) -> object:
    """A rod_forces/command stamped k (or ``ns``), with any efforts and names."""
    msg = joint_state(k, [], np.asarray(effort, float))
    if ns is not None:
        msg.header.stamp = T['builtin_interfaces/msg/Time'](sec=ns // 10**9,
                                                            nanosec=ns % 10**9)
    msg.name = list(names)
    return msg


def ramp_run(tmp: Path, name: str, **kwargs: object) -> tuple[Path, np.ndarray]:
    """1 s: the sine bag's forces (a ramp per rod), error zero; returns the bag and forces."""
    t = times(200)
    ref = line_reference(t)
    forces = np.column_stack([100.0 + 500.0 * t, -200.0 - 1500.0 * t, np.full_like(t, 50.0)])
    return write_bag(tmp / name, list(range(200)), ref, ref, forces, **kwargs), forces  # type: ignore[arg-type]


def test_the_plants_copy_holds_the_commands_the_recorder_lost(tmp_path: Path) -> None:
    """45 commands in a row missing from /rod_forces/command (a 10-deep writer the recorder
    lagged behind) but in the plant's /rod_forces/received: the account and the metrics
    are the clean bag's; without the plant's copy they show the loss, and a note says so."""
    clean, forces = ramp_run(tmp_path, 'clean')
    lost = frozenset(range(50, 95))
    bag, _ = ramp_run(tmp_path, 'lost', wire_lost=lost)
    run = load_run(bag)
    m, reference_m = analyze_run(run), analyze_run(load_run(clean))
    assert m['commands'] == reference_m['commands']
    assert (m['commands']['received'], m['commands']['applied']) == (200, 199)
    assert m['warnings'] == [] and m['tip_error'] == reference_m['tip_error']
    np.testing.assert_array_equal(run.rod_forces, forces)
    wire, _ = ramp_run(tmp_path, 'wire', wire_lost=lost, received=False)
    w = analyze_run(load_run(wire))
    assert w['commands']['received'] == 200 - len(lost)
    assert w['commands']['states_without_applied_command'] == len(lost)
    assert w['warnings'][0] == ('WARNING: the bag has no /rod_forces/received (the plant\'s '
                                'copy): the commands are those /rod_forces/command recorded')


def test_malformed_and_duplicate_stamp_commands_are_counted_not_fatal(tmp_path: Path) -> None:
    """One command with 2 efforts and one injected with the stamp of step 20: exactly those."""
    clean, forces = ramp_run(tmp_path, 'clean')
    extra = {10: [('/rod_forces/command', command(10, [1.0, 2.0]))],
             20: [('/rod_forces/command', command(20, [9e3, 9e3, 9e3]))]}
    bag, _ = ramp_run(tmp_path, 'injected', extra=extra)
    run = load_run(bag)
    m = analyze_run(run)
    assert m['rejected_messages'] == {'/rod_forces/command': {'bad_length': 1}}
    assert m['rejected_total'] == 1
    c = m['commands']
    assert (c['received'], c['applied'], c['applied_late'], c['unverified']) == (201, 199, 0, 1)
    assert (c['not_applied'], c['not_applied_reasons']) == (1, {'duplicate_stamp': 1})
    assert c['states_without_applied_command'] == 0 and c['states_checked'] == 199
    # the metrics use the command the plant applied: the same as the clean bag's
    np.testing.assert_array_equal(run.rod_forces, forces)
    reference_m = analyze_run(load_run(clean))
    assert m['rod_forces'] == reference_m['rod_forces']
    assert m['tip_error'] == reference_m['tip_error']
    assert len(m['warnings']) == 2
    assert m['warnings'][0].startswith('WARNING: 1 message(s) of /rod_forces/command rejected '
                                       '(bad_length)')
    assert 'effort: 2 values, expected 3' in m['warnings'][0]
    assert m['warnings'][1].startswith('WARNING: 1 rod_forces/command message(s) not applied')
    # a bag of the head alone: the gantry's efforts read 0 (it was clamped at home)
    assert ('0.100000 s: [0.0, 0.0, 9000.0, 9000.0, 9000.0] N (duplicate_stamp)'
            in m['warnings'][1])
    text = format_metrics(m)
    assert text.count('WARNING') == 2 and 'not applied' in text
    # the command line prints it and writes the counts, exit 0
    assert main(['analyze', str(bag), '--out', str(tmp_path / 'a')]) == 0
    written = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert written['rejected_messages'] == {'/rod_forces/command': {'bad_length': 1}}
    assert written['commands']['not_applied'] == 1


def test_the_applied_command_is_the_one_the_next_effort_shows(tmp_path: Path) -> None:
    """An injected command that came first and was applied: the controller's is the one
    not applied, and the metrics use the injected forces, as the plant did."""
    t = times(50)
    ref = line_reference(t)
    forces = np.column_stack([np.full_like(t, 10.0), np.full_like(t, 20.0), np.full_like(t, 30.0)])
    injected = forces.copy()
    injected[25] = [-5.0, 6.0, -7.0]
    # the bag: the injected command at step 25 first, then the controller's; step 26's
    # effort is the injected one (the plant took the first and dropped the second)
    bag = write_bag(tmp_path / 'first', list(range(50)), ref, ref, injected,
                    extra={25: [('/rod_forces/command', command(25, [10.0, 20.0, 30.0]))]})
    run = load_run(bag)
    c = analyze_run(run)['commands']
    assert (c['applied'], c['not_applied_reasons'], c['unverified']) == (
        49, {'duplicate_stamp': 1}, 1)
    assert c['not_applied_examples'] == [
        '0.125000 s: [0.0, 0.0, 10.0, 20.0, 30.0] N (duplicate_stamp)']
    np.testing.assert_array_equal(run.rod_forces[25], [-5.0, 6.0, -7.0])


def test_saturated_commands_match_the_clipped_effort() -> None:
    from engraver_ros.analysis.commands import matches_applied
    assert matches_applied((1.0, 2.0, 3.0), (1.0, 2.0, 3.0))
    assert matches_applied((9000.0, -2.0, -7000.0), (5000.0, -2.0, -5000.0))  # L = 5 kN
    assert not matches_applied((9000.0, -2.0, -7000.0), (5000.0, -2.0, -4000.0))  # two limits
    assert not matches_applied((9000.0, 6000.0, 0.0), (5000.0, 6000.0, 0.0))  # 6 kN > L
    assert not matches_applied((9000.0, 1.0, 0.0), (-5000.0, 1.0, 0.0))  # sign
    assert not matches_applied((1.0, 2.0, 3.0), (0.0, 0.0, 0.0))  # braked: zero


def test_every_reason_a_node_drops_a_message_is_counted_once(tmp_path: Path) -> None:
    """Non-finite, wrong names, off the grid, duplicate, old and far-future stamps, bytes
    that do not decode: each skipped and counted once; the metrics are the clean bag's."""
    clean, _ = ramp_run(tmp_path, 'clean')
    t = times(200)
    nan_tip = T['geometry_msgs/msg/PointStamped'](
        header=header(30), point=T['geometry_msgs/msg/Point'](x=math.nan, y=0.0, z=0.0))
    far = reference(0, np.zeros(3))
    far.header.stamp = T['builtin_interfaces/msg/Time'](sec=1000, nanosec=0)
    off_grid = joint_state(40, [0.4, 0.41, 0.42], np.zeros(3), [0.0] * 3)
    off_grid.header.stamp.nanosec += 1
    extra = {
        30: [('/tip/state', nan_tip)],
        40: [('/joint_states', off_grid),
             ('/joint_states', joint_state(40, [0.4, 0.41, 0.42], np.zeros(3), [0.0] * 3))],
        50: [('/joint_states', joint_state(45, [0.4, 0.41, 0.42], np.zeros(3), [0.0] * 3)),
             ('/tip/reference', far),
             ('/rod_forces/command', command(50, [1.0, 2.0, 3.0], ('rod_1', 'rod_9', 'rod_3')))],
        60: [('/tip/reference', reference(60, line_reference(t)[60]))],
    }
    bag, _ = ramp_run(tmp_path, 'dirty', extra=extra)
    m = analyze_run(load_run(bag))
    assert m['rejected_messages'] == {
        '/joint_states': {'off_grid': 1, 'duplicate_stamp': 2},
        '/rod_forces/command': {'bad_names': 1},
        '/tip/reference': {'out_of_window': 1, 'duplicate_stamp': 1},
        '/tip/state': {'non_finite': 1}}
    assert m['rejected_total'] == 7 and m['timing']['out_of_order'] == 2
    assert m['commands']['not_applied'] == 0 and m['faults_total'] == 0
    assert len(m['warnings']) == 6  # one line per topic and reason
    assert sum(int(w.split()[1]) for w in m['warnings']) == 7
    base = analyze_run(load_run(clean))
    for key in ('samples', 'tip_error', 'rod_forces', 'convergence_time_s'):
        assert m[key] == base[key], key
    assert m['samples'] == 200  # the tip state of step 30 is there once, valid


def test_stamp_screening() -> None:
    """Off the grid, a lone far-future jump, duplicates and old stamps go; a real gap stays."""
    from engraver_ros.analysis.checks import Rejections, Sample, screen_stamps
    ms = 1_000_000
    stamps = [0, 5 * ms, 10 * ms + 1, 15 * ms, 1000 * 10**9, 20 * ms, 15 * ms, 10 * ms,
              3 * 10**9, 3 * 10**9 + 5 * ms]
    rejections = Rejections()
    kept = screen_stamps('/x', [Sample(s, ()) for s in stamps], RATE_HZ, rejections)
    assert [k.stamp for k in kept] == [0, 5 * ms, 15 * ms, 20 * ms, 3 * 10**9,
                                       3 * 10**9 + 5 * ms]
    assert rejections.counts == {'/x': {'off_grid': 1, 'out_of_window': 1,
                                        'duplicate_stamp': 1, 'old_stamp': 1}}
    # commands: only the grid and the window (duplicates are told apart by the efforts)
    rejections = Rejections()
    kept = screen_stamps('/c', [Sample(s, ()) for s in stamps], RATE_HZ, rejections,
                         order=False)
    assert len(kept) == 8 and rejections.total == 2
    # a first stamp far ahead of the stream that follows
    rejections = Rejections()
    kept = screen_stamps('/y', [Sample(s, ()) for s in (500 * 10**9, 0, 5 * ms)], RATE_HZ,
                         rejections)
    assert [k.stamp for k in kept] == [0, 5 * ms]
    assert rejections.counts == {'/y': {'out_of_window': 1}}
    # without a rate the grid is not checked (the reading says so: see load_run's notes)
    assert len(screen_stamps('/z', [Sample(10 * ms + 1, ())], None, Rejections())) == 1


def test_undecodable_bytes_are_counted(tmp_path: Path) -> None:
    t = times(20)
    ref = line_reference(t)
    path = tmp_path / 'garbage'
    writer = BagWriter(path, custom_data={'rate_hz': str(RATE_HZ)})
    for k in range(20):
        ns = stamp(k)[0]
        for topic, msg in (('/tip/reference', reference(k, ref[k])),
                           ('/joint_states', joint_state(k, [0.4] * 3, np.zeros(3), [0.0] * 3)),
                           ('/rod_forces/command', command(k, [1.0, 2.0, 3.0])),
                           ('/tip/state', T['geometry_msgs/msg/PointStamped'](
                               header=header(k), point=T['geometry_msgs/msg/Point'](
                                   x=0.0, y=0.0, z=-0.5)))):
            msgtype = type(msg).__msgtype__  # type: ignore[attr-defined]
            writer.write(topic, msgtype, ns, bytes(TS.serialize_cdr(msg, msgtype)))
    writer.write('/tip/state', 'geometry_msgs/msg/PointStamped', 0, b'\x00\x01\x00\x00\x07')
    writer.close()
    m = analyze_run(load_run(path))
    assert m['rejected_messages'] == {'/tip/state': {'undecodable': 1}}
    # the states' efforts are zero and the commands are not: nothing was applied
    c = m['commands']
    assert (c['applied'], c['not_applied'], c['unverified']) == (0, 19, 1)
    assert c['states_without_reasons'] == {'zero_force': 19}


def test_held_commands_are_applied_late_and_states_without_command_counted(
        tmp_path: Path) -> None:
    """Realtime: no command for steps 40..42: states 41..43 hold the command of step 39."""
    t = times(100)
    ref = line_reference(t)
    forces = np.column_stack([100.0 * t, -300.0 * t, np.full_like(t, 7.0)])
    bag = write_bag(tmp_path / 'held', list(range(100)), ref, ref, forces,
                    no_command=frozenset({0, 1, 40, 41, 42}))
    m = analyze_run(load_run(bag))
    c = m['commands']
    assert (c['received'], c['applied'], c['not_applied'], c['unverified']) == (95, 94, 0, 1)
    # states 1 and 2: no command yet (zero force); 41..43: the command of step 39, held
    assert c['states_without_reasons'] == {'zero_force': 2, 'held_command': 3}
    assert any('5 state(s) without an applied command' in w for w in m['warnings'])


def statuses(level: int = 0, **counters: dict[str, str]) -> list[object]:
    return [node_status(node, values, level if node == 'controller' else 0,
                        'no joint_states for 1.0 s' if level else 'ok')
            for node, values in counters.items()]


def test_fault_counters_of_the_last_status_warn(tmp_path: Path) -> None:
    diag = statuses(
        level=2,
        plant_simulator={'steps': '200', 'braked_steps': '5', 'saturated_steps': '0',
                         'late_commands': '0', 'skipped_periods': '3.0000',
                         'latency_p50_ms': '0.2500', 'missed_fraction': '0.0150'},
        controller={'commands': '200', 'dropped_bad_state_old_stamp': '2',
                    'zero_commands': '0', 'law': 'pd'},
        sensor_node={'missing_reference': '0', 'published_wrenches': '600'},
        bag_recorder={'write_errors': '1', 'messages /clock': '201'})
    bag, _ = ramp_run(tmp_path, 'faulty', statuses=diag)
    m = analyze_run(load_run(bag))
    assert m['faults'] == {
        'bag_recorder': {'write_errors': 1},
        'controller': {'dropped_bad_state_old_stamp': 2, 'zero_commands': 0},
        'plant_simulator': {'braked_steps': 5, 'late_commands': 0, 'saturated_steps': 0,
                            'skipped_periods': 3},
        'sensor_node': {'missing_reference': 0}}
    assert m['faults_total'] == 11
    assert m['node_status']['controller'] == {'level': 'ERROR',
                                              'message': 'no joint_states for 1.0 s'}
    assert m['warnings'] == [
        'WARNING: bag_recorder: write_errors = 1 (/diagnostics, last status)',
        'WARNING: controller: dropped_bad_state_old_stamp = 2 (/diagnostics, last status)',
        'WARNING: plant_simulator: braked_steps = 5 (/diagnostics, last status)',
        'WARNING: plant_simulator: skipped_periods = 3 (/diagnostics, last status)',
        'WARNING: controller: last status ERROR: no joint_states for 1.0 s']
    text = format_metrics(m)
    assert text.count('WARNING') == 5
    assert 'fault counters (/diagnostics, last status): total 11' in text
    # bringup's entry points give the same warnings
    assert fault_report(bag)['warnings'] == m['warnings']
    summary = run_metrics(bag)
    assert (summary['faults_total'], summary['warnings']) == (11, m['warnings'])


def test_fault_report_of_a_bag_without_the_run(tmp_path: Path) -> None:
    """A run that failed early: the /diagnostics figures, and why the rest is missing."""
    path = tmp_path / 'early'
    writer = BagWriter(path)
    msg = T['diagnostic_msgs/msg/DiagnosticArray'](header=header(0), status=statuses(
        level=2, controller={'dropped_bad_state': '4'}))
    writer.write('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 0,
                 bytes(TS.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray')))
    writer.close()
    report = fault_report(path)
    assert report['faults'] == {'controller': {'dropped_bad_state': 4}}
    assert (report['faults_total'], report['commands']) == (4, None)
    assert report['warnings'][0].startswith('WARNING: the run could not be read, only '
                                            '/diagnostics: bag ')
    assert 'no topic /tip/reference' in report['warnings'][0]
    assert report['warnings'][1:] == [
        'WARNING: controller: dropped_bad_state = 4 (/diagnostics, last status)',
        'WARNING: controller: last status ERROR: no joint_states for 1.0 s']
    with pytest.raises(BagError, match='does not exist'):
        fault_report(tmp_path / 'missing')


def test_a_clean_bag_has_no_fault_and_no_warning(bags: dict[str, Path]) -> None:
    for name in ('sine', 'pulse'):
        m = analyze_run(load_run(bags[name]))
        assert (m['faults_total'], m['rejected_total'], m['warnings']) == (0, 0, [])
        assert m['rejected_messages'] == {}
        c = m['commands']
        n = m['samples']
        assert (c['received'], c['applied'], c['not_applied'], c['unverified']) == (
            n, n - 1, 0, 1)
        assert c['states_without_applied_command'] == 0
        text = format_metrics(m)
        assert 'WARNING' not in text and text.endswith('no warnings')
    assert analyze_run(load_run(bags['pulse']))['faults'] == {'plant_simulator': {}}

"""Benchmark of the node graph: lockstep and realtime runs of six processes, the echo's
floor beside them, and the targets (docs/graph.md)."""

from __future__ import annotations

from .core import run_benchmark

__all__ = ['GRAPH_TARGETS', 'graph_verdicts', 'print_graph_benchmark',
           'run_graph_benchmark']


#: SCHED_FIFO priority of the benchmark's extra realtime run at the first rate.
DEFAULT_FIFO_PRIORITY = 50


def run_graph_benchmark(output_dir: str = 'bags/bench', repeats: int = 3,
                        realtime_rates_hz: tuple[float, ...] = (1000.0, 500.0, 250.0),
                        kinematics: tuple[str, ...] = ('head_only', 'tcp')
                        ) -> dict[str, float]:
    """The full graph of separate processes: lockstep 7 s paper runs, then realtime.

    Figures: the machine's speed now (a core plant step), the platform's floor (a
    JointState echo through a second process, paced at 1 kHz and back to back: round
    trips and the CPU of both ends; the lockstep ceiling 1 / back-to-back p50), the
    lockstep real-time factor (sim s per wall s while stepping) of ``repeats`` runs
    (median and best) with each node's CPU time per step in the median run, and in
    realtime at each rate the achieved rate, the command latency (state sampled ->
    command at the plant) p50/p99/max, the share of missed periods (and the skipped ones)
    and how many states the controller answered without their own reference; at the
    first rate once more with the plant and controller at SCHED_FIFO, where permitted.
    Each kinematic mode after the first (``tcp``: the whole 5-DOF machine) gets its own
    lockstep runs and 1 kHz realtime run, its figures prefixed ``tcp_``; the lockstep runs
    are repeated with the six nodes in one process (``bringup --composed``), prefixed
    ``composed_`` (its CPU is one process's, ``..._cpu_us_per_step_composed``).
    """
    import shutil

    from ..launcher import fifo_permitted
    from .echo import measure_echo

    shutil.rmtree(output_dir, ignore_errors=True)
    figures: dict[str, float] = {}
    figures['machine_plant_step_us'] = run_benchmark(quick=True)['plant_step_us']
    for label, rate in (('paced_1khz', 1000.0), ('back_to_back', None)):
        echo = measure_echo(2000, rate)
        for key in ('rtt_p50_ms', 'rtt_p99_ms', 'cpu_us_per_round_trip',
                    'pong_cpu_us_per_round_trip'):
            figures[f'echo_{label}_{key}'] = echo[key]
    # the platform's ceiling for lockstep: one state and one command cross two processes
    # per step, so no six-process lockstep run steps faster than the bare echo's round trip
    figures['lockstep_ceiling_real_time_factor'] = 1.0 / figures['echo_back_to_back_rtt_p50_ms']
    lockstep_cases = [(kin, False, '' if i == 0 else f'{kin}_')
                      for i, kin in enumerate(kinematics)]
    lockstep_cases += [(kin, True, 'composed_' if i == 0 else f'composed_{kin}_')
                       for i, kin in enumerate(kinematics)]
    for kin, composed, prefix in lockstep_cases:
        figures.update(_lockstep_figures(output_dir, repeats, kin, composed, prefix))
    cases = [(rate, 0, kinematics[0]) for rate in realtime_rates_hz]
    if realtime_rates_hz and fifo_permitted(DEFAULT_FIFO_PRIORITY):
        cases.insert(1, (realtime_rates_hz[0], DEFAULT_FIFO_PRIORITY, kinematics[0]))
    if realtime_rates_hz:
        cases += [(realtime_rates_hz[0], 0, kin) for kin in kinematics[1:]]
    for rate, priority, kin in cases:
        tag = (f'{kin}_' if kin != kinematics[0] else '') + f'realtime_{rate:g}hz' \
            + (f'_fifo{priority}' if priority else '')
        figures.update(_realtime_figures(output_dir, tag, rate, priority, kin))
    return figures


def _lockstep_figures(output_dir: str, repeats: int, kin: str, composed: bool,
                      prefix: str) -> dict[str, float]:
    """One lockstep case of run_graph_benchmark: ``repeats`` runs, the median's figures
    prefixed ``prefix``."""
    import statistics

    from ..analysis import last_status
    from ..launcher import BringupOptions, bringup

    figures: dict[str, float] = {}
    runs = []
    for i in range(repeats):
        lock = bringup(BringupOptions(scenario='paper_simulation.yaml',
                                      output_dir=output_dir, name=f'{prefix}lockstep_{i}',
                                      progress=None, kinematics=kin, composed=composed))
        runs.append((float(last_status(lock.bag_path, 'plant_simulator')[
            'real_time_factor']), lock))
    runs.sort(key=lambda r: r[0])
    rtf, median = runs[len(runs) // 2]
    figures[f'{prefix}lockstep_real_time_factor_median'] = rtf
    figures[f'{prefix}lockstep_real_time_factor_best'] = runs[-1][0]
    figures[f'{prefix}lockstep_real_time_factor_worst'] = runs[0][0]
    figures[f'{prefix}lockstep_wall_s_incl_startup'] = statistics.median(
        r[1].wall_s for r in runs)
    per_step = max(median.cpu_steps, 1)
    for node, cpu in sorted(median.cpu_s.items()):
        figures[f'{prefix}lockstep_cpu_us_per_step_{node}'] = cpu / per_step * 1e6
    if median.cpu_s:
        figures[f'{prefix}lockstep_cpu_us_per_step_total'] = (
            sum(median.cpu_s.values()) / per_step * 1e6)
    return figures


def _realtime_figures(output_dir: str, tag: str, rate: float, priority: int,
                      kin: str) -> dict[str, float]:
    """One realtime run of run_graph_benchmark, its figures prefixed ``tag``."""
    from ..analysis import last_status
    from ..launcher import BringupOptions, bringup

    figures: dict[str, float] = {}
    real = bringup(BringupOptions(
        scenario='paper_simulation.yaml', output_dir=output_dir, name=tag,
        mode='realtime', rate_hz=rate, progress=None, check_counts=False,
        extra={'sensor_node': ['-p', f'sensors.rate_hz:={rate!r}']},
        rt_priority=priority, kinematics=kin))
    plant = last_status(real.bag_path, 'plant_simulator')
    for key in ('achieved_rate_hz', 'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms',
                'missed_fraction', 'periods', 'skipped_periods'):
        figures[f'{tag}_{key}'] = float(plant.get(key, 'nan'))
    # the controller's side: states answered without their own reference (an older
    # one), states not answered at all (no reference, or a stale one), and the plant's
    # braked steps, as when the reference chain is starved of CPU
    ctrl = last_status(real.bag_path, 'controller')
    figures[f'{tag}_states_without_their_reference'] = float(
        ctrl.get('compute_missed_fraction', 'nan'))
    figures[f'{tag}_unanswered_states'] = float(ctrl.get('unanswered_states', 0))
    figures[f'{tag}_braked_steps'] = float(plant.get('braked_steps', 0))
    if real.cpu_s:
        figures[f'{tag}_cpu_us_per_period_total'] = (sum(real.cpu_s.values())
                                                     / max(real.cpu_steps, 1) * 1e6)
    return figures


#: Issue 11's targets: total CPU per lockstep step [us], lockstep real-time factor
#: (median), realtime 1 kHz missed share, p99 latency over the paced echo's p99.
GRAPH_TARGETS = {'cpu_us_per_step': 800.0, 'lockstep_real_time_factor': 2.5,
                 'missed_fraction': 0.01, 'p99_over_echo_p99': 1.5}


def graph_verdicts(figures: dict[str, float]) -> dict[str, bool]:
    """Each target of :data:`GRAPH_TARGETS` met or not, per kinematic mode present
    (the head-only figures unprefixed, the others prefixed with their mode)."""
    echo = figures['echo_paced_1khz_rtt_p99_ms']
    out: dict[str, bool] = {}
    prefixes = ['', *sorted({k.split('_lockstep_')[0] + '_' for k in figures
                             if '_lockstep_real_time_factor_median' in k})]
    for p in prefixes:
        t = GRAPH_TARGETS
        if f'{p}lockstep_cpu_us_per_step_total' in figures:
            out[f'{p}cpu_us_per_step'] = (figures[f'{p}lockstep_cpu_us_per_step_total']
                                          <= t['cpu_us_per_step'])
        out[f'{p}lockstep_real_time_factor'] = (
            figures[f'{p}lockstep_real_time_factor_median'] >= t['lockstep_real_time_factor'])
        if f'{p}realtime_1000hz_missed_fraction' in figures:
            out[f'{p}realtime_1000hz_missed'] = (figures[f'{p}realtime_1000hz_missed_fraction']
                                                 < t['missed_fraction'])
            out[f'{p}realtime_1000hz_p99'] = (figures[f'{p}realtime_1000hz_latency_p99_ms']
                                              <= t['p99_over_echo_p99'] * echo)
    return out


def print_graph_benchmark(figures: dict[str, float]) -> None:
    """Print the graph figures with their targets."""
    for key, value in figures.items():
        print(f'{key:<52} {value:12.4f}')
    t = GRAPH_TARGETS
    print(f'targets: CPU <= {t["cpu_us_per_step"]:g} us per lockstep step (six processes), '
          f'lockstep >= {t["lockstep_real_time_factor"]:g}x real time (median), realtime '
          f'1 kHz < {t["missed_fraction"]:.0%} missed and p99 <= {t["p99_over_echo_p99"]:g}x '
          f'the paced echo\'s p99 ({figures["echo_paced_1khz_rtt_p99_ms"]:.2f} ms here)')
    print(f'platform floor (bare two-process JointState echo, same run): back to back '
          f'{figures["echo_back_to_back_rtt_p50_ms"]:.3f} ms p50 per round trip, so lockstep '
          f'<= {figures["lockstep_ceiling_real_time_factor"]:.2f}x real time with zero work; '
          f'{figures["echo_back_to_back_cpu_us_per_round_trip"]:.0f} us of CPU per round trip '
          f'(the pong alone {figures["echo_back_to_back_pong_cpu_us_per_round_trip"]:.0f} us)')
    for name, ok in graph_verdicts(figures).items():
        print(f'target {name}: {"meets" if ok else "MISSES"}')

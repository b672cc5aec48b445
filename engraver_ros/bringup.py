"""Start the six nodes as separate processes, run a scenario, stop them, check the bag."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import yaml

from .bagfile import bag_name, read_summary
from .core import load_controller_config, load_machine_params, load_scenario
from .paths import config_file

__all__ = ['NODES', 'BringupError', 'BringupResult', 'bringup', 'node_commands']

#: The executables in start order (the plant last: it owns sim time).
NODES = ('bag_recorder', 'sensor_node', 'controller', 'inverse_kinematics',
         'trajectory_generator', 'plant_simulator')


#: Nodes off the loop's critical path (lockstep: plant -> controller -> plant) run at a
#: lower CPU priority, so that on a small machine the loop is not kept waiting for a core.
#: In lockstep the references run ahead (and the loop waits for them if they are late); in
#: realtime they must keep up with the wall clock, so only the recorder and the sensors
#: are in the background there.
BACKGROUND = {'lockstep': frozenset({'bag_recorder', 'sensor_node', 'inverse_kinematics',
                                     'trajectory_generator'}),
              'realtime': frozenset({'bag_recorder', 'sensor_node'})}


def _background() -> None:
    os.nice(BACKGROUND_NICE)


#: Realtime: the loop's processes get SCHED_FIFO ``rt_priority`` where permitted (the
#: reference chain at normal priority; FIFO for it too starved the niced recorder and
#: sensors so much that the loop waited on them: 38-55 % missed periods against 8-17 %).
REALTIME_LOOP = {'plant_simulator': 0, 'controller': 0}

#: Default SCHED_FIFO priority of the realtime loop: 0, normal scheduling. 50 (what
#: ros2_control's controller manager asks for) helps while the machine can carry the loop,
#: but on an overloaded one it starves the reference chain (see docs/graph.md).
DEFAULT_RT_PRIORITY = 0


def fifo_permitted(priority: int) -> bool:
    """Whether this process may give a child SCHED_FIFO ``priority`` (root, CAP_SYS_NICE or
    an rtprio limit); tried on this process and undone."""
    if not hasattr(os, 'SCHED_FIFO') or priority <= 0:
        return False
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        os.sched_setscheduler(0, policy, param)
    except (OSError, ValueError):
        return False
    return True


def _realtime_loop(priority: int) -> Any:
    def apply() -> None:
        try:  # the whole process: its DDS threads are on the loop too
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            pass
    return apply


#: Niceness added to the background nodes.
BACKGROUND_NICE = 15


class BringupError(RuntimeError):
    """A node failed to start or died, or the run did not complete."""


@dataclass
class BringupResult:
    """What a run produced."""

    bag_path: Path
    steps: int
    wall_s: float
    summary: dict[str, Any] = field(default_factory=dict)
    log_dir: Path | None = None
    #: CPU time of each node [s] from the plant's first reported step to the end of
    #: recording (Linux /proc; empty elsewhere)
    cpu_s: dict[str, float] = field(default_factory=dict)
    #: plant steps taken over the period of ``cpu_s``
    cpu_steps: int = 0
    #: sim seconds per wall second while stepping, as the plant reported it (0: unknown)
    real_time_factor: float = 0.0


def node_commands(files: list[Path], run_file: Path, law: str | None, rate_hz: float,
                  mode: str, seed: int | None, python: str = sys.executable,
                  extra: dict[str, list[str]] | None = None) -> dict[str, list[str]]:
    """The command line of each node, as a user would type it in its own terminal."""
    commands = {}
    for name in NODES:
        cmd = [python, '-m', f'engraver_ros.nodes.{name}', '--ros-args']
        for f in files:
            cmd += ['--params-file', str(f)]
        cmd += ['-p', f'rate_hz:={rate_hz!r}', '-p', f'mode:={mode}']
        if name == 'controller' and law is not None:
            cmd += ['-p', f'controller.law:={law}']
        if name == 'plant_simulator':
            # controller, sensor_node and bag_recorder; the plant and the recorder
            cmd += ['-p', 'wait_for_subscribers:=3', '-p', 'wait_for_command_subscribers:=2',
                    '-p', 'wait_for_reference:=true']
            if seed is not None:
                cmd += ['-p', f'scenario.disturbance.seed:={seed}']
        if name == 'bag_recorder':
            cmd += ['--params-file', str(run_file), '-p', 'use_sim_time:=true']
        cmd += (extra or {}).get(name, [])
        commands[name] = cmd
    return commands


def _stop(procs: dict[str, subprocess.Popen[bytes]], names: list[str], timeout_s: float) -> None:
    for name in names:
        proc = procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for name in names:
        proc = procs.get(name)
        if proc is None:
            continue
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _cpu_s(procs: dict[str, subprocess.Popen[bytes]]) -> dict[str, float]:
    """User + system CPU time [s] of each running process so far (from /proc)."""
    tick = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
    out = {}
    for name, proc in procs.items():
        try:
            fields = Path(f'/proc/{proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        except (OSError, IndexError):
            continue
        out[name] = (int(fields[11]) + int(fields[12])) / tick
    return out


def _tail(path: Path, lines: int = 8) -> str:
    try:
        return '\n'.join(path.read_text(errors='replace').splitlines()[-lines:])
    except OSError:
        return ''


def bringup(params_files: list[str] | None = None, scenario: str = 'paper_simulation.yaml',
            law: str | None = None, machine: str = 'machine.yaml', rate_hz: float = 1000.0,
            mode: str = 'lockstep', seed: int | None = None, output_dir: str | Path = 'bags',
            storage: str = 'mcap', name: str | None = None, timeout_s: float | None = None,
            progress: TextIO | None = sys.stderr,
            extra: dict[str, list[str]] | None = None,
            check_counts: bool | None = None,
            rt_priority: int = DEFAULT_RT_PRIORITY) -> BringupResult:
    """Run a scenario through the node graph and return the checked bag.

    Args:
        params_files: controller parameter files (default: ``<law>.yaml``, else
            computed_torque.yaml); machine and scenario files are added.
        scenario: scenario parameter file (name in the config folder, or a path).
        law: override the files' ``controller.law``.
        machine: machine parameter file.
        rate_hz: loop rate [Hz]; mode: lockstep or realtime.
        seed: override the random disturbance's seed.
        output_dir: where the bag goes; name: the bag's folder name (default
            ``<UTC time>_<law>_<scenario>``).
        storage: mcap or sqlite3.
        timeout_s: wall-time bound of the run (default 60 s + 20x the scenario).
        progress: stream for the progress bar (None: quiet).
        extra: more command-line arguments per node name.
        check_counts: require one state and one command per plant step in the bag
            (default: in lockstep; in realtime a late command may miss its step).
        rt_priority: realtime only: SCHED_FIFO priority (1-99) of the plant and the
            controller where the system permits it (0: normal scheduling); a note goes to
            ``progress`` when it is not permitted.

    Raises:
        ConfigError, FileNotFoundError: a parameter file is missing or invalid.
        BringupError: a node died or the run did not finish in time.
        ValueError: ``rt_priority`` is outside 0..99.
    """
    if not 0 <= rt_priority <= 99:
        raise ValueError(f'rt_priority must be 0..99, got {rt_priority}')
    machine_file = config_file(machine)
    load_machine_params(machine_file)
    law_files = [config_file(f) for f in (params_files or [])] or [
        config_file(f'{law or "computed_torque"}.yaml')]
    config = load_controller_config(*law_files)
    active_law = law or config.law
    scenario_file = config_file(scenario)
    scen = load_scenario(scenario_file)
    steps = round(scen.duration_s * rate_hz)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = name or bag_name(active_law, scen.name, datetime.now(UTC))
    bag_path = out / bag
    log_dir = out / '.logs' / bag
    log_dir.mkdir(parents=True, exist_ok=True)
    gains = {k: {'kp': list(map(float, _as_list(v[0]))), 'kd': list(map(float, _as_list(v[1])))}
             for k, v in config.gains.items()}
    seed_used = seed if seed is not None else scen.disturbance.get('seed', 0)
    run = {'/**': {'ros__parameters': {
        'output_dir': str(out), 'bag_name': bag, 'storage': storage,
        'run': {'law': active_law, 'scenario': scen.name, 'seed': int(seed_used),
                'gains_json': json.dumps(gains)}}}}
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='engraver_run_',
                                     delete=False) as tmp:
        yaml.safe_dump(run, tmp)
        run_file = Path(tmp.name)
    files = [machine_file, *law_files, scenario_file]
    env = os.environ.copy()
    # Fast DDS's asynchronous publication adds a thread hop per message: in lockstep the
    # loop is latency-bound, so publish synchronously unless the user chose otherwise.
    env.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', 'SYNCHRONOUS')
    commands = node_commands(files, run_file, law, rate_hz, mode, seed, extra=extra)
    fifo = mode == 'realtime' and rt_priority > 0 and fifo_permitted(rt_priority)
    if mode == 'realtime' and rt_priority > 0 and not fifo and progress is not None:
        progress.write(f'  note: SCHED_FIFO {rt_priority} not permitted here; the plant and '
                       'the controller run with normal scheduling\n')
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs: dict[str, Any] = {}
    monitor = _Monitor()
    t0 = time.monotonic()
    cpu_start: dict[str, float] = {}
    first_step = 0
    cpu_end: dict[str, float] = {}
    limit = timeout_s if timeout_s is not None else 60.0 + 20.0 * scen.duration_s
    try:
        for node in NODES:
            logs[node] = open(log_dir / f'{node}.log', 'wb')
            procs[node] = subprocess.Popen(commands[node], stdout=logs[node],
                                           stderr=subprocess.STDOUT, env=env,
                                           preexec_fn=_background
                                           if node in BACKGROUND.get(mode, frozenset())
                                           else _realtime_loop(
                                               max(1, rt_priority - REALTIME_LOOP[node]))
                                           if fifo and node in REALTIME_LOOP else None)
        while True:
            monitor.spin(0.05)
            for node, proc in procs.items():
                if proc.poll() is not None:
                    raise BringupError(f'{node} exited with code {proc.returncode}:\n'
                                       f'{_tail(log_dir / f"{node}.log")}')
            if not cpu_start and monitor.plant_steps > 0:
                cpu_start, first_step = _cpu_s(procs), monitor.plant_steps
            if progress is not None:
                _progress(progress, monitor.sim_time_s, scen.duration_s)
            if monitor.finished:
                break
            if time.monotonic() - t0 > limit:
                raise BringupError(f'the run did not finish within {limit:.0f} s (sim time '
                                   f'{monitor.sim_time_s:.3f} s of {scen.duration_s} s); '
                                   f'logs in {log_dir}')
        if monitor.failure:
            raise BringupError(f'plant_simulator: {monitor.failure}')
        wall = time.monotonic() - t0
        if progress is not None and progress.isatty():
            _progress(progress, scen.duration_s, scen.duration_s)
            progress.write('\n')
        # the background nodes (sensors, recorder) may be behind: wait until the recorder
        # has written every state and then has had nothing new for a second
        deadline = time.monotonic() + 60.0
        last, quiet_since = -1, time.monotonic()
        while time.monotonic() < deadline:
            monitor.spin(0.25)
            if monitor.recorded_total != last:
                last, quiet_since = monitor.recorded_total, time.monotonic()
            elif (monitor.recorded_states >= monitor.plant_steps
                  and time.monotonic() - quiet_since > 1.0):
                break
        cpu_end = _cpu_s(procs)
    finally:
        _stop(procs, [n for n in NODES if n != 'bag_recorder'], 10.0)
        _stop(procs, ['bag_recorder'], 20.0)
        for f in logs.values():
            f.close()
        monitor.close()
        run_file.unlink(missing_ok=True)
    summary = read_summary(bag_path)
    strict = mode == 'lockstep' if check_counts is None else check_counts
    for topic in ('/joint_states', '/rod_forces/command') if strict else ('/joint_states',):
        count = summary.counts.get(topic, 0)
        if count != steps:
            raise BringupError(f'{bag_path}: {count} {topic} messages for {steps} plant steps')
    from .analysis import run_metrics

    cpu = {n: cpu_end[n] - cpu_start[n] for n in cpu_end if n in cpu_start}
    return BringupResult(bag_path=bag_path, steps=steps, wall_s=wall,
                         summary=run_metrics(bag_path), log_dir=log_dir, cpu_s=cpu,
                         cpu_steps=steps - first_step,
                         real_time_factor=monitor.real_time_factor)


def _as_list(value: Any) -> list[Any]:
    return list(value) if isinstance(value, (list, tuple)) else [value] * 3


def _progress(stream: TextIO, t: float, total: float) -> None:
    """A progress bar in sim time: redrawn in place on a terminal, else every 10 %."""
    tty = stream.isatty()
    tenth = int(10 * t / total) if total > 0 else 0
    if not tty:
        if tenth <= getattr(_progress, 'last', -1) and t < total:
            return
        _progress.last = tenth  # type: ignore[attr-defined]
    width = 30
    frac = min(max(t / total, 0.0), 1.0) if total > 0 else 0.0
    bar = '#' * int(frac * width)
    line = f'  sim time {t:7.3f} / {total:.3f} s [{bar:<{width}}] {frac * 100:5.1f} %'
    stream.write(f'\r{line}' if tty else f'{line}\n')
    stream.flush()


#: Recorder counters that go on after a run (status streams): not waited for.
_STATUS_TOPICS = frozenset({'messages /diagnostics', 'messages /rosout',
                            'messages /parameter_events'})


class _Monitor:
    """A small rclpy node in this process: follows /clock and the plant's status."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('engraver_bringup', context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0
        self.plant_steps = -1
        self.real_time_factor = 0.0
        self.recorded_states = 0
        self.recorded_total = 0
        self.finished = False
        self.failure = ''
        # the plant's status (2 Hz) carries its sim time: no 1 kHz /clock reader here
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if status.hardware_id == 'bag_recorder':
                counts = {kv.key: int(kv.value) for kv in status.values
                          if kv.key.startswith('messages /') and kv.value.isdigit()
                          and kv.key not in _STATUS_TOPICS}
                self.recorded_states = counts.get('messages /joint_states', 0)
                self.recorded_total = sum(counts.values())
            if status.hardware_id != 'plant_simulator':
                continue
            for kv in status.values:
                if kv.key == 'sim_time_s':
                    self.sim_time_s = float(kv.value)
                elif kv.key == 'steps':
                    self.plant_steps = int(kv.value)
                elif kv.key == 'real_time_factor':
                    self.real_time_factor = float(kv.value)
            if status.message.startswith('finished'):
                self.finished = True
            elif status.level == 2 and 'diverged' in status.message:
                self.finished, self.failure = True, status.message

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

"""Start the six nodes as separate processes, run a scenario, stop them, check the bag."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from . import dds
from .analysis.faults import LEVEL_NAMES
from .bag import BagError, bag_name, read_summary
from .core import ConfigError
from .core.parameter_files import (
    REPLACEABLE,
    RunFiles,
    resolve_run_files,
    write_parameter_file,
)
from .core.sensors import decimation
from .paths import config_file

__all__ = ['BRINGUP_SETS', 'NODES', 'REPLACEABLE', 'BringupError', 'BringupResult', 'bringup',
           'check_sensor_rate', 'node_commands', 'run_duration_s']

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


#: ROS domains bringup picks from when ROS_DOMAIN_ID is not set: above the test helpers'
#: range (1..200), within what Fast DDS's default port mapping allows (<= 232).
AUTO_DOMAINS = range(201, 233)


class DomainLock:
    """A ROS domain held by one bringup of this machine (an flock'ed file per domain).

    Two bringups started at once on one machine pick different domains, so neither
    hears the other's graph. The lock goes with the process (also when it is killed).
    """

    def __init__(self, domain: int, handle: Any | None) -> None:
        self.domain = domain
        self._handle = handle

    @classmethod
    def acquire(cls, env: dict[str, str]) -> DomainLock:
        """The domain of ``env['ROS_DOMAIN_ID']`` when set, else the first free one.

        Raises:
            BringupError: ROS_DOMAIN_ID is not an integer in 0..232, or every automatic
                domain is held by another bringup.
        """
        given = env.get('ROS_DOMAIN_ID', '').strip()
        if given:
            try:
                domain = int(given)
            except ValueError:
                domain = -1
            if not 0 <= domain <= 232:
                raise BringupError(f'ROS_DOMAIN_ID must be an integer 0..232, got {given!r}')
            return cls(domain, None)
        lock = cls.first_free(AUTO_DOMAINS)
        if lock is None:
            raise BringupError(f'every ROS domain {AUTO_DOMAINS.start}..'
                               f'{AUTO_DOMAINS.stop - 1} is held by another engraver bringup '
                               'on this machine; set ROS_DOMAIN_ID to choose one')
        return lock

    @classmethod
    def first_free(cls, domains: Iterable[int]) -> DomainLock | None:
        """Lock the first of ``domains`` no other process of this user holds (None: all held)."""
        import fcntl

        folder = Path(tempfile.gettempdir()) / f'engraver_ros_domains_{os.getuid()}'
        folder.mkdir(parents=True, exist_ok=True)
        for domain in domains:
            handle = open(folder / f'{domain}.lock', 'w')  # held while the graph runs
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            return cls(domain, handle)
        return None

    def release(self) -> None:
        """Let another bringup take the domain."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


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
    #: the ROS domain the graph ran on
    domain_id: int = 0


#: Parameters bringup sets on the command line of the nodes (after the files, so they
#: would silently win over a file): a file setting one is an error naming the option.
BRINGUP_SETS: dict[str, str] = {
    'rate_hz': '--rate-hz', 'mode': '--mode',
    'wait_for_subscribers': 'engraver bringup (the graph it starts)',
    'wait_for_command_subscribers': 'engraver bringup (the graph it starts)',
    'wait_for_reference': 'engraver bringup (the graph it starts)',
    'exit_when_finished': 'engraver bringup (it stops the graph in order)',
    'hold_start': 'engraver bringup (it releases the plant once the references are out)',
    'wait_for_readers': 'engraver bringup (the graph it starts)',
    'wait_for_status_readers': 'engraver bringup (the graph it starts)',
    'wait_for_data_readers': 'engraver bringup (the graph it starts)',
    'use_sim_time': 'engraver bringup (the recorder stamps in sim time)',
    'output_dir': '--output-dir', 'bag_name': '--name', 'storage': '--storage',
    'run.law': 'engraver bringup (--law and the files)', 'run.scenario': 'engraver bringup',
    'run.seed': 'engraver bringup (--seed and the files)',
    'run.gains_json': 'engraver bringup (the files)',
    'run.replaced': 'engraver bringup (--replace)',
}


#: The trajectory generator's lead with a user's controller or IK in the loop (lockstep):
#: a reader of rclpy's default depth (10) holds every reference in flight (at most
#: lead + 1), where the default lead of 200 comes in batches of 100 that overflow it.
SHALLOW_LEAD_STEPS = 6


def kinematics_parameter_file(kinematics: str) -> Path:
    """A temporary parameter file setting ``machine.kinematics`` for every node (the
    caller removes it)."""
    return write_parameter_file(
        {'/**': {'ros__parameters': {'machine': {'kinematics': kinematics}}}},
        'engraver_kinematics_')


def run_duration_s(run: RunFiles, rate_hz: float) -> float:
    """The run's length [s]: the scenario's, or for a program with 0 its planned end (the
    program is read and planned here, so a bad one fails before any node starts).

    Raises:
        ValueError: the program is wrong (ProgramError, PlanError: file and line).
    """
    scen = run.scenario
    if not scen.is_program:
        return scen.duration_s
    from .nc.run import load_program_run

    planned = load_program_run(scen.trajectory, run.machine, rate_hz,
                               mode=run.machine.kinematics)
    return scen.duration_s if scen.duration_s > 0 else planned.end_s


def check_sensor_rate(run: RunFiles, rate_hz: float) -> None:
    """Refuse a ``sensors.rate_hz`` of the files that does not divide ``rate_hz``.

    0 (the default) is every plant sample, whatever the rate.

    Raises:
        ConfigError: the two rates, named, do not fit.
    """
    sensor = run.node_value('sensor_node', 'sensors.rate_hz', 0.0)
    if isinstance(sensor, (int, float)) and sensor > 0:
        try:
            decimation(rate_hz, float(sensor))
        except ValueError as err:
            raise ConfigError(f'sensors.rate_hz ({float(sensor):g} Hz) does not fit rate_hz '
                              f'({rate_hz:g} Hz, --rate-hz): {err}') from err


def node_commands(files: list[Path], run_file: Path, law: str | None, rate_hz: float,
                  mode: str, seed: int | None, python: str = sys.executable,
                  extra: dict[str, list[str]] | None = None,
                  replace: Sequence[str] = (),
                  lead_steps: int | None = None) -> dict[str, list[str]]:
    """The command line of each node, as a user would type it in its own terminal (none
    for the nodes in ``replace``; ``lead_steps``: the trajectory generator's, if set)."""
    commands = {}
    for name in NODES:
        if name in replace:
            continue
        cmd = [python, '-m', f'engraver_ros.nodes.{name}', '--ros-args']
        for f in files:
            cmd += ['--params-file', str(f)]
        cmd += ['-p', f'rate_hz:={rate_hz!r}', '-p', f'mode:={mode}']
        if name == 'controller' and law is not None:
            cmd += ['-p', f'controller.law:={law}']
        if name == 'trajectory_generator':
            # its references go out live, not as history: to the IK (or its replacement),
            # the sensor node (unless replaced: a user's may not read them), the recorder
            readers = 2 + ('sensor_node' not in replace)
            # nc/status (a program's) to the plant and the recorder
            cmd += ['-p', f'wait_for_readers:={readers}', '-p', 'wait_for_status_readers:=2']
            if lead_steps is not None:
                cmd += ['-p', f'lead_steps:={lead_steps}']
        if name == 'sensor_node':
            # its outputs' one reader, the recorder, before it reads anything
            cmd += ['-p', 'wait_for_readers:=1']
        if name == 'controller':
            # its commands to the plant and the recorder (volatile: from the first one)
            cmd += ['-p', 'wait_for_readers:=2']
        if name == 'inverse_kinematics':
            # the controller (or its replacement) and the recorder, so that a volatile
            # reader gets the first joint references too
            cmd += ['-p', 'wait_for_readers:=2']
        if name == 'plant_simulator':
            # controller, sensor_node and bag_recorder; the plant and the recorder
            cmd += ['-p', 'wait_for_subscribers:=3', '-p', 'wait_for_command_subscribers:=2',
                    '-p', 'wait_for_data_readers:=1',
                    '-p', 'wait_for_reference:=true', '-p', 'exit_when_finished:=false']
            if seed is not None:
                cmd += ['-p', f'scenario.disturbance.seed:={seed}']
        if name == 'bag_recorder':
            cmd += ['--params-file', str(run_file), '-p', 'use_sim_time:=true']
        cmd += (extra or {}).get(name, [])
        commands[name] = cmd
    return commands


def _stop(procs: dict[str, subprocess.Popen[bytes]], names: list[str], timeout_s: float,
          together: bool = False) -> None:
    """Stop the nodes ``names``: SIGINT, wait; SIGKILL past the deadline.

    A node stops on the first SIGINT (run_node: its loop ends, it waits until its readers
    have acknowledged what it published, the recorder drains and finalizes its bag) and
    ignores later signals, so there is no SIGTERM step: one that has not exited by the
    deadline (``timeout_s`` for all) is killed (a recorder killed so leaves a bag for
    ``engraver bag repair``). One at a time, in the order given (downstream readers
    last), every reader of a stopping node is alive and acknowledges at once; readers
    stopping at the same moment never acknowledge, and the writer would wait its bound.
    ``together``: all signalled at once, for nodes whose readers among them have nothing
    left to acknowledge (the plant has stopped: no step makes new data; the recorder,
    stopped after them, acknowledges what they send it).
    """
    deadline = time.monotonic() + timeout_s
    live = [proc for name in names
            if (proc := procs.get(name)) is not None and proc.poll() is None]
    for proc in live:
        if together:
            proc.send_signal(signal.SIGINT)
    for proc in live:
        if not together:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class BringupInterrupted(BringupError):
    """bringup stopped the graph on SIGINT or SIGTERM (the message says where the bag is).

    Attributes:
        signum: The signal received.
        exit_code: 128 + signum, as a shell reports a process ended by it (130, 143).
    """

    def __init__(self, signum: int, message: str) -> None:
        super().__init__(message)
        self.signum = signum
        self.exit_code = 128 + signum


class _Interrupted(Exception):
    """Raised in bringup's loops once a stop signal was noted (caught there)."""


class _StopSignals:
    """SIGINT and SIGTERM during a bringup: the first is noted, later ones are ignored.

    The nodes run in sessions of their own (a terminal's Ctrl-C reaches bringup only);
    bringup's loops see the note and stop the graph in order, the recorder last.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():  # else: no handlers
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        """Raise _Interrupted once a signal was noted."""
        if self.signum is not None:
            raise _Interrupted

    def restore(self) -> None:
        """Put the handlers back that were there before."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def error(self, bag_path: Path, sim_time_s: float, log_dir: Path) -> BringupInterrupted:
        """The error to raise once the graph is stopped: the signal and the bag's state."""
        assert self.signum is not None
        name = signal.Signals(self.signum).name
        try:
            summary = read_summary(bag_path)
            topics = ', '.join(f'{summary.counts.get(t, 0)} {t}'
                               for t in ('/joint_states', '/rod_forces/command'))
            bag = (f'bag {bag_path} is complete ({summary.message_count} messages: '
                   f'{topics})')
        except BagError as err:
            bag = str(err)
        return BringupInterrupted(self.signum, f'interrupted by {name} at sim time '
                                  f'{sim_time_s:.3f} s: every node stopped; {bag}; logs '
                                  f'in {log_dir}')


def _death(node: str, returncode: int) -> str:
    """How a node's process ended: its exit code, or the signal that killed it."""
    if returncode < 0:
        try:
            return f'{node} was killed by {signal.Signals(-returncode).name}'
        except ValueError:
            return f'{node} was killed by signal {-returncode}'
    return f'{node} exited with code {returncode}'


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


def _check_alive(procs: dict[str, subprocess.Popen[bytes]], log_dir: Path) -> None:
    """Raise BringupError naming the first started process that has ended, with its log's
    tail."""
    for node, proc in procs.items():
        if proc.poll() is not None:
            raise BringupError(f'{_death(node, proc.returncode)}:\n'
                               f'{_tail(log_dir / f"{node}.log")}')


def _wait_for_references(monitor: _Monitor, check: Callable[[], None], log_dir: Path,
                         limit_s: float) -> None:
    """Wait until the trajectory generator reports its first references published.

    Args:
        check: Called while waiting (raises if a node died or a signal came).

    Raises:
        BringupError: no such report came within ``limit_s``.
    """
    start = time.monotonic()
    while True:
        status = monitor.statuses.get('trajectory_generator')
        if status is not None and not status[1].startswith('waiting for'):
            return
        check()
        if time.monotonic() - start > limit_s:
            raise BringupError(f'the trajectory generator did not start within {limit_s:.0f} s '
                               f'({status[1] if status else "never heard"}); logs in {log_dir}')
        monitor.spin(0.05)


def _tail(path: Path, lines: int = 8) -> str:
    try:
        return '\n'.join(path.read_text(errors='replace').splitlines()[-lines:])
    except OSError:
        return ''


def bringup(params_files: list[str] | None = None, scenario: str | None = None,
            law: str | None = None, machine: str | None = None, rate_hz: float = 1000.0,
            mode: str = 'lockstep', seed: int | None = None, output_dir: str | Path = 'bags',
            storage: str = 'mcap', name: str | None = None, timeout_s: float | None = None,
            progress: TextIO | None = sys.stderr,
            extra: dict[str, list[str]] | None = None,
            check_counts: bool | None = None,
            rt_priority: int = DEFAULT_RT_PRIORITY,
            program: str | None = None, kinematics: str | None = None,
            composed: bool = False, replace: Sequence[str] = (),
            user_nodes: Sequence[Sequence[str]] = (),
            domain_id: int | None = None) -> BringupResult:
    """Run a scenario through the node graph and return the checked bag.

    Args:
        params_files: parameter files, classified by their keys' namespaces
            (``core.parameter_files.resolve_run_files``): machine.*, controller.*,
            scenario.*; other keys go to their nodes. A class no file holds gets its
            default file: machine.yaml, ``<law>.yaml`` (else computed_torque.yaml),
            paper_simulation.yaml.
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
        program: a part program (a path, or a name in config/programs) to run instead of
            the scenario's trajectory: the scenario file defaults to program.yaml, and the
            run ends with the program (its planned end plus the settling time).
        kinematics: override the machine file's ``machine.kinematics`` (head_only or
            tcp) for every node.
        composed: run the six nodes in one process on one executor
            (:mod:`engraver_ros.nodes.composed`) instead of six processes: the same
            arguments per node, the same topics and bag (no niceness or SCHED_FIFO).
        replace: nodes of :data:`REPLACEABLE` not to start: the graph waits for a node of
            the user's on the same topics and domain instead (lockstep waits as for its
            own: never a substituted value; the plant's liveness bound ends a run whose
            replacement never answers). The bag's custom_data ``replaced`` names them;
            with the controller replaced, its ``law`` is ``replaced``.
        user_nodes: command lines of the user's own nodes, started as processes in the
            run's environment (its domain) with the graph, logged to ``user_<i>.log``
            beside the nodes' logs, stopped with it; one that exits early fails the run.
        domain_id: the ROS domain of the run (default: ROS_DOMAIN_ID if set, else the
            first domain no other bringup of this machine holds).

    Raises:
        ConfigError, FileNotFoundError: a parameter file is missing or invalid.
        BringupError: a node died or the run did not finish in time.
        ValueError: ``rt_priority`` is outside 0..99.
    """
    if not 0 <= rt_priority <= 99:
        raise ValueError(f'rt_priority must be 0..99, got {rt_priority}')
    replace = tuple(dict.fromkeys(replace))
    unknown = [n for n in replace if n not in REPLACEABLE]
    if unknown:
        raise ValueError(f'replace: {", ".join(unknown)} cannot be replaced (replaceable: '
                         f'{", ".join(REPLACEABLE)})')
    if composed and (replace or user_nodes):
        raise ValueError('composed runs the six nodes of the package in one process: '
                         'replace and user_nodes need the separate processes')
    for i, argv in enumerate(user_nodes):
        if not argv or not all(isinstance(a, str) for a in argv):
            raise ValueError(f'user_nodes[{i}]: a command line is a non-empty list of '
                             f'strings, got {argv!r}')
    files_given = list(params_files or [])
    program_file_: Path | None = None
    if program is not None:
        from .nc.run import PROGRAM_SCENARIO, program_parameter_file

        program_file_ = program_parameter_file(program)
        files_given.append(str(program_file_))
        scenario = scenario or PROGRAM_SCENARIO
    kinematics_file: Path | None = None
    try:
        resolved = resolve_run_files(files_given, find=config_file, machine=machine,
                                     scenario=scenario, law=law, command='bringup',
                                     set_by=BRINGUP_SETS)
        if kinematics is not None:
            kinematics_file = kinematics_parameter_file(kinematics)
            resolved = resolved.with_kinematics(kinematics, kinematics_file)
        config, scen = resolved.controller, resolved.scenario
        check_sensor_rate(resolved, rate_hz)
        duration_s = run_duration_s(resolved, rate_hz)
    except BaseException:
        for tmp_file in (program_file_, kinematics_file):
            if tmp_file is not None:
                tmp_file.unlink(missing_ok=True)
        raise
    active_law = 'replaced' if 'controller' in replace else law or config.law
    steps = round(duration_s * rate_hz)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = name or bag_name(active_law, scen.name, datetime.now(UTC))
    bag_path = out / bag
    log_dir = out / '.logs' / bag
    log_dir.mkdir(parents=True, exist_ok=True)
    gains = {k: {'kp': list(map(float, _as_list(v[0]))), 'kd': list(map(float, _as_list(v[1]))),
                 'gantry_kp': list(map(float, _as_list(config.gantry_gains[k][0], 2))),
                 'gantry_kd': list(map(float, _as_list(config.gantry_gains[k][1], 2)))}
             for k, v in config.gains.items()}
    seed_used = seed if seed is not None else scen.disturbance.get('seed', 0)
    run = {'/**': {'ros__parameters': {
        'output_dir': str(out), 'bag_name': bag, 'storage': storage,
        'run': {'law': active_law, 'scenario': scen.name, 'seed': int(seed_used),
                # the user's controller's gains are its own
                'gains_json': '' if 'controller' in replace else json.dumps(gains),
                'replaced': ','.join(replace)}}}}
    run_file = write_parameter_file(run, 'engraver_run_')
    files = list(resolved.files)
    env = dds.graph_env()
    # a graph of its own: a domain no other bringup here holds, discovery on this host
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    domain = DomainLock.acquire(env)
    env['ROS_DOMAIN_ID'] = str(domain.domain)
    if 'ROS_LOCALHOST_ONLY' not in env:
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    lead = None
    if mode == 'lockstep' and {'controller', 'inverse_kinematics'} & set(replace) \
            and resolved.node_value('trajectory_generator', 'lead_steps') is None:
        lead = SHALLOW_LEAD_STEPS
    commands = node_commands(files, run_file, law, rate_hz, mode, seed, extra=extra,
                             replace=replace, lead_steps=lead)
    for i, argv in enumerate(user_nodes):
        commands[f'user_{i}'] = list(argv)
    # what the user must see also when quiet: the domain to start a node on, refusals
    notices = progress or sys.stderr
    if replace:
        notices.write(
            f'  replaced: {", ".join(replace)}: the graph waits for your node(s) on '
            f'ROS_DOMAIN_ID={domain.domain} (ROS_AUTOMATIC_DISCOVERY_RANGE='
            f'{env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")})'
            + (f'; references go out {lead} steps ahead (lead_steps), so that a reader of '
               "rclpy's default depth (10) loses none" if lead is not None else '') + '\n')
    fifo = mode == 'realtime' and rt_priority > 0 and fifo_permitted(rt_priority)
    if mode == 'realtime' and rt_priority > 0 and not fifo and progress is not None:
        progress.write(f'  note: SCHED_FIFO {rt_priority} not permitted here; the plant and '
                       'the controller run with normal scheduling\n')
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs: dict[str, Any] = {}
    monitor = _Monitor(domain.domain, replace, notices=notices)
    t0 = time.monotonic()
    cpu_start: dict[str, float] = {}
    first_step = 0
    cpu_end: dict[str, float] = {}
    limit = timeout_s if timeout_s is not None else 60.0 + 20.0 * duration_s
    stops = _StopSignals()
    if composed:
        node_args = log_dir / 'composed_nodes.json'
        node_args.write_text(json.dumps({name: cmd[3:] for name, cmd in commands.items()},
                                        indent=1), encoding='utf-8')
        commands = {'composed': [sys.executable, '-m', 'engraver_ros.nodes.composed',
                                 str(node_args)]}
    try:
        # the plant is held (hold_start) until the trajectory generator's first references
        # are out: they wait for its readers to match (late joiners), and a plant stepping
        # before them would count the wait as a late reference. It starts with the others
        # (its start-up overlaps theirs) and is released then.
        hold_plant = 'plant_simulator' in commands and 'trajectory_generator' in commands
        if hold_plant:
            commands['plant_simulator'] = [*commands['plant_simulator'],
                                           '-p', 'hold_start:=true']
        for node in commands:
            logs[node] = open(log_dir / f'{node}.log', 'wb')
            procs[node] = subprocess.Popen(commands[node], stdout=logs[node],
                                           stderr=subprocess.STDOUT, env=env,
                                           # a terminal's Ctrl-C goes to bringup only,
                                           # which stops the graph in order
                                           start_new_session=True,
                                           preexec_fn=None if composed else _background
                                           if node in BACKGROUND.get(mode, frozenset())
                                           else _realtime_loop(
                                               max(1, rt_priority - REALTIME_LOOP[node]))
                                           if fifo and node in REALTIME_LOOP else None)
        if hold_plant:
            def check() -> None:
                _check_alive(procs, log_dir)
                stops.check()

            _wait_for_references(monitor, check, log_dir, limit)
            monitor.release_plant(check, limit)
        while True:
            monitor.spin(0.05)
            stops.check()
            _check_alive(procs, log_dir)
            if not cpu_start and monitor.plant_steps > 0:
                cpu_start, first_step = _cpu_s(procs), monitor.plant_steps
            if progress is not None:
                _progress(progress, monitor.sim_time_s, duration_s)
            if monitor.finished:
                break
            if time.monotonic() - t0 > limit:
                raise BringupError(f'the run did not finish within {limit:.0f} s (sim time '
                                   f'{monitor.sim_time_s:.3f} s of {duration_s:g} s); '
                                   f'logs in {log_dir}')
        if monitor.failure:
            raise BringupError(f'{monitor.failure}\n{monitor.describe()}\n'
                               f'  the bag holds the run up to there; logs in {log_dir}')
        wall = time.monotonic() - t0
        if progress is not None and progress.isatty():
            _progress(progress, duration_s, duration_s)
            progress.write('\n')
        # the recorder (niced) may be behind: wait until it has written every state, so
        # that the plant's bounded wait for its readers' acknowledgements (ACK_WAIT_S)
        # holds what is left; the sensors' backlog is drained when they stop
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and monitor.recorded_states < monitor.plant_steps:
            monitor.spin(0.05)
            stops.check()
        cpu_end = _cpu_s(procs)
    except _Interrupted:
        pass  # the graph is stopped below, then the signal is reported
    except BringupError as err:
        # what the graph refused comes first: it is often why the run failed
        refused = monitor.refusal_report()
        if refused:
            raise BringupError(f'{refused}\n{err}') from err
        raise
    finally:
        # the plant first (sim time stops), then upstream to the recorder's producers
        if composed:
            _stop(procs, ['composed'], 30.0)
        else:
            # the plant, then the user's nodes, then the package's upstream of the recorder
            users = [n for n in procs if n.startswith('user_')]
            _stop(procs, ['plant_simulator'], 15.0)
            _stop(procs, [*users, *[n for n in reversed(NODES)
                                    if n not in ('plant_simulator', 'bag_recorder')]],
                  15.0, together=True)
            _stop(procs, ['bag_recorder'], 20.0)
        stops.restore()
        for f in logs.values():
            f.close()
        monitor.close()
        domain.release()
        run_file.unlink(missing_ok=True)
        for tmp_file in (program_file_, kinematics_file):
            if tmp_file is not None:
                tmp_file.unlink(missing_ok=True)
    if stops.signum is not None:
        raise stops.error(bag_path, monitor.sim_time_s, log_dir)
    read_summary(bag_path)
    from .analysis import run_metrics

    metrics = run_metrics(bag_path)
    if scen.is_program and scen.duration_s == 0.0:
        steps = _program_end_step(bag_path)
    # the bag is complete: one state per plant step (messages the nodes would refuse, as
    # injected ones, are counted apart by the analysis), and in lockstep the command the
    # plant applied at every step
    strict = mode == 'lockstep' if check_counts is None else check_counts
    # every accepted state, also those before the first command (the analysis' samples
    # start there: a realtime run whose reference chain starts late has fewer)
    if metrics['states'] != steps:
        raise BringupError(f'{bag_path}: {metrics["states"]} /joint_states samples for '
                           f'{steps} plant steps')
    account = metrics.get('commands') or {}
    applied = account.get('applied', 0) + account.get('unverified', 0)
    if strict and applied != steps:
        raise BringupError(f'{bag_path}: {applied} applied /rod_forces/command for {steps} '
                           'plant steps')

    cpu = {n: cpu_end[n] - cpu_start[n] for n in cpu_end if n in cpu_start}
    return BringupResult(bag_path=bag_path, steps=steps, wall_s=wall,
                         summary=metrics, log_dir=log_dir, cpu_s=cpu,
                         cpu_steps=steps - first_step,
                         real_time_factor=monitor.real_time_factor,
                         domain_id=domain.domain)


def _program_end_step(bag_path: Path) -> int:
    """A program run's length in steps: the end its last nc/status gives (a feed override
    or hold moves it from the planned one).

    Raises:
        BringupError: the bag has no nc/status, or the last one is not the finish.
    """
    from .bag import read_messages

    statuses = read_messages(bag_path, 'nc/status')
    if not statuses:
        raise BringupError(f'{bag_path}: no nc/status: the program run has no end')
    newest = max(statuses, key=lambda m: (m[1].header.stamp.sec, m[1].header.stamp.nanosec))
    last = newest[1].status[0]
    values = {kv.key: kv.value for kv in last.values}
    if values.get('state') != 'finished':
        raise BringupError(f'{bag_path}: the last nc/status is {values.get("state")!r} at '
                           f'line {values.get("line")}, not the program\'s finish')
    return int(values['end_step'])


def _as_list(value: Any, count: int = 3) -> list[Any]:
    """A gain as its list: a scalar is one value per joint (``count``)."""
    return list(value) if isinstance(value, (list, tuple)) else [value] * count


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


class _Monitor:
    """A small rclpy node in this process: follows /clock and the plant's status."""

    def __init__(self, domain_id: int, replaced: Sequence[str] = (),
                 notices: TextIO | None = None) -> None:
        """Follow the graph on ``domain_id``; a node's refusal of a message is written to
        ``notices`` as it is reported (None: not written)."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('engraver_bringup', context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.replaced = tuple(replaced)
        self.sim_time_s = 0.0
        self.plant_steps = -1
        self.real_time_factor = 0.0
        self.recorded_states = 0
        self.finished = False
        self.failure = ''
        #: every node's last status: name -> (level, message)
        self.statuses: dict[str, tuple[str, str]] = {}
        #: wall time [s, time.monotonic()] of each node's last status
        self.heard: dict[str, float] = {}
        self.notices = notices
        #: what each node refused: node -> counter -> (its count, the first one's text)
        self.refusals: dict[str, dict[str, tuple[int, str]]] = {}
        # the plant's status (2 Hz) carries its sim time: no 1 kHz /clock reader here
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            node = status.hardware_id
            level = LEVEL_NAMES.get(int.from_bytes(status.level, 'little')
                                    if isinstance(status.level, bytes) else int(status.level),
                                    'UNKNOWN')
            self.statuses[node] = (level, status.message)
            self.heard[node] = time.monotonic()
            self._note_refusals(node, {kv.key: kv.value for kv in status.values})
            if status.message.startswith('failed:') and not self.failure:
                # a node that cannot go on without substituting a value ends the run
                self.finished, self.failure = True, f'{node}: {status.message}'
            if status.hardware_id == 'bag_recorder':
                for kv in status.values:
                    if kv.key == 'messages /joint_states' and kv.value.isdigit():
                        self.recorded_states = int(kv.value)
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

    def _note_refusals(self, node: str, values: dict[str, str]) -> None:
        """Keep a node's refusal counts and first reasons; write a new one at once."""
        mine = self.refusals.setdefault(node, {})
        for key, text in values.items():
            if not key.startswith('first '):
                continue
            counter = key.removeprefix('first ')
            base = counter.split(' ', 1)[0]  # 'incompatible_qos <topic>' counts as one
            count = int(values[base]) if values.get(base, '').isdigit() else 1
            if counter not in mine and self.notices is not None:
                self.notices.write(f'  refused: {node}: {text} (counted as {counter})\n')
                self.notices.flush()
            mine[counter] = (count, text)

    def refusal_report(self) -> str:
        """What the nodes refused and why, one line per kind, or '' when nothing was."""
        lines = [f'  {node}: {count} x {counter}; the first: {text}'
                 for node, kinds in sorted(self.refusals.items())
                 for counter, (count, text) in sorted(kinds.items())]
        return ('messages refused (the count and the first of each kind):\n'
                + '\n'.join(lines)) if lines else ''

    def release_plant(self, check: Callable[[], None], limit_s: float) -> None:
        """Set the plant's ``hold_start`` false through its parameter service.

        Args:
            check: Called while waiting (raises if a node died or a signal came).
            limit_s: Longest wait for the service and its answer [s].

        Raises:
            BringupError: no answer within ``limit_s``, or the plant refused (the reason).
        """
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, 'plant_simulator')
        deadline = time.monotonic() + limit_s
        while not client.services_are_ready():
            check()
            if time.monotonic() > deadline:
                raise BringupError(f"the plant's parameter service did not come within "
                                   f'{limit_s:.0f} s: it was not released')
            self.spin(0.05)
        future = client.set_parameters([Parameter('hold_start', value=False)])
        while not future.done():
            check()
            if time.monotonic() > deadline:
                raise BringupError(f'the plant did not answer its release within {limit_s:.0f} s')
            self.spin(0.05)
        response = future.result()
        result = response.results[0] if response is not None and response.results else None
        if result is None or not result.successful:
            raise BringupError('the plant refused its release: '
                               f'{result.reason if result is not None else "no result"}')

    def describe(self) -> str:
        """Each node's last status, and how long ago it was heard (a stalled node is silent)."""
        now = time.monotonic()
        lines = []
        for node in NODES:
            if node in self.replaced and node not in self.statuses:
                lines.append(f"  {node}: replaced by the user's node (which publishes no "
                             'status of its own under this name)')
                continue
            if node not in self.statuses:
                lines.append(f'  {node}: never heard on /diagnostics')
                continue
            level, message = self.statuses[node]
            age = now - self.heard[node]
            silent = f' (silent for {age:.1f} s: not responding)' if age > 3.0 else ''
            lines.append(f'  {node}: {level} {message}{silent}')
        return '\n'.join(lines)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

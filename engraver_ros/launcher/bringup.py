"""Start the six nodes as separate processes, run a scenario, stop them, check the bag.

:func:`bringup` runs in phases: the files are resolved (and a program planned) before
anything starts (:func:`_resolve`); the run is laid out: bag, parameter files, command
lines, environment and domain (:func:`_plan`); the graph runs (:class:`_GraphRun`: start,
follow, drain, stop in order); the bag is checked (:func:`_checked_result`).
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from ..bag import bag_name, read_messages
from ..core.parameter_files import RunFiles, resolve_run_files, write_parameter_file
from ..paths import config_file
from . import dds
from .commands import (
    BRIDGE,
    BRINGUP_SETS,
    NODES,
    SHALLOW_LEAD_STEPS,
    bridge_command,
    check_sensor_rate,
    composed_command,
    kinematics_parameter_file,
    law_gains,
    node_commands,
    run_duration_s,
    run_parameters,
)
from .domains import DomainLock
from .errors import BringupError
from .monitor import RunMonitor, progress_bar, wait_for_references, wait_for_viewer
from .options import BringupOptions
from .processes import check_alive, cpu_s, fifo_permitted, scheduling, start_nodes, stop_graph
from .signals import Interrupted, StopSignals

__all__ = ['BringupResult', 'bringup']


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


def bringup(options: BringupOptions) -> BringupResult:
    """Run a scenario through the node graph and return the checked bag.

    Args:
        options: What to run and how (:class:`BringupOptions`: every option, its default
            and meaning).

    Raises:
        ConfigError, FileNotFoundError: a parameter file is missing or invalid.
        BringupError: a node died or the run did not finish in time
            (BringupInterrupted: stopped by SIGINT or SIGTERM).
    """
    plan = _plan(options)
    graph = _GraphRun(plan)
    graph.run()
    if graph.stops.signum is not None:
        raise graph.stops.error(plan.bag_path, graph.monitor.sim_time_s, plan.log_dir)
    return _checked_result(plan, graph)


@dataclass
class _Plan:
    """A run laid out before any process starts."""

    options: BringupOptions
    files: RunFiles
    duration_s: float
    steps: int
    bag_path: Path
    log_dir: Path
    commands: dict[str, list[str]]
    env: dict[str, str]
    domain: DomainLock
    #: SCHED_FIFO priority of the realtime loop (0: normal scheduling)
    fifo_priority: int
    #: where what the user must see also when quiet goes (the domain, refusals)
    notices: TextIO
    #: the run's temporary parameter files, removed when the graph has stopped
    temp_files: list[Path]

    @property
    def limit_s(self) -> float:
        """The run's wall-time bound [s]."""
        timeout = self.options.timeout_s
        return timeout if timeout is not None else 60.0 + 20.0 * self.duration_s

    def remove_temp_files(self) -> None:
        for tmp_file in self.temp_files:
            tmp_file.unlink(missing_ok=True)


def _resolve(options: BringupOptions) -> tuple[RunFiles, float, list[Path]]:
    """The run's files (a program's and the kinematics' as temporary parameter files), and
    its duration [s]: a bad file or program fails here, and leaves no temporary file."""
    from ..nc.run import program_run_files

    temp: list[Path] = []
    try:
        files_given, scenario, program = program_run_files(
            options.program, [str(f) for f in options.params_files], options.scenario)
        if program is not None:
            temp.append(program)
        resolved = resolve_run_files(files_given, find=config_file, machine=options.machine,
                                     scenario=scenario, law=options.law, command='bringup',
                                     set_by=BRINGUP_SETS)
        if options.kinematics is not None:
            temp.append(kinematics_parameter_file(options.kinematics))
            resolved = resolved.with_kinematics(options.kinematics, temp[-1])
        check_sensor_rate(resolved, options.rate_hz)
        duration_s = run_duration_s(resolved, options.rate_hz)
    except BaseException:
        for tmp_file in temp:
            tmp_file.unlink(missing_ok=True)
        raise
    return resolved, duration_s, temp


def _plan(options: BringupOptions) -> _Plan:
    """Lay the run out: its bag and logs, the recorder's parameters, the command lines,
    the environment on a domain of its own, the scheduling (notes written as decided)."""
    resolved, duration_s, temp = _resolve(options)
    replace = tuple(options.replace)
    config, scen = resolved.controller, resolved.scenario
    active_law = 'replaced' if 'controller' in replace else options.law or config.law
    out = Path(options.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = options.name or bag_name(active_law, scen.name, datetime.now(UTC))
    log_dir = out / '.logs' / bag
    log_dir.mkdir(parents=True, exist_ok=True)
    seed = options.seed if options.seed is not None else scen.disturbance.get('seed', 0)
    run_file = write_parameter_file(
        run_parameters(out, bag, options.storage, active_law, scen.name, seed,
                       law_gains(config.gains, config.gantry_gains), replace),
        'engraver_run_')
    temp.append(run_file)
    env = dds.graph_env()
    # a graph of its own: a domain no other bringup here holds, discovery on this host
    if options.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(options.domain_id)
    domain = DomainLock.acquire(env)
    env['ROS_DOMAIN_ID'] = str(domain.domain)
    if 'ROS_LOCALHOST_ONLY' not in env:
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    lead = None
    if options.mode == 'lockstep' and {'controller', 'inverse_kinematics'} & set(replace) \
            and resolved.node_value('trajectory_generator', 'lead_steps') is None:
        lead = SHALLOW_LEAD_STEPS
    commands = node_commands(list(resolved.files), run_file, options.law, options.rate_hz,
                             options.mode, options.seed, extra=options.extra,
                             replace=replace, lead_steps=lead)
    for i, argv in enumerate(options.user_nodes):
        commands[f'user_{i}'] = list(argv)
    notices = options.progress or sys.stderr
    if options.view:
        commands[BRIDGE] = bridge_command(options.view_host, options.view_port)
        _view_notice(options, notices)
    if replace:
        notices.write(
            f'  replaced: {", ".join(replace)}: the graph waits for your node(s) on '
            f'ROS_DOMAIN_ID={domain.domain} (ROS_AUTOMATIC_DISCOVERY_RANGE='
            f'{env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")})'
            + (f'; references go out {lead} steps ahead (lead_steps), so that a reader of '
               "rclpy's default depth (10) loses none" if lead is not None else '') + '\n')
    return _Plan(options=options, files=resolved, duration_s=duration_s,
                 steps=round(duration_s * options.rate_hz), bag_path=out / bag,
                 log_dir=log_dir, commands=commands, env=env, domain=domain,
                 fifo_priority=_fifo_priority(options), notices=notices, temp_files=temp)


def _view_notice(options: BringupOptions, notices: TextIO) -> None:
    """Where the Foxglove app connects (``--view``), and a warning for an address other
    than this machine's own."""
    from ..bridge import host_warning

    warning = host_warning(options.view_host)
    if warning is not None:
        notices.write(f'WARNING: {warning}\n')
    notices.write(f'  view: Foxglove on ws://{options.view_host}:{options.view_port} '
                  '(layout: config/foxglove/engraver_layout.json)\n')


def _fifo_priority(options: BringupOptions) -> int:
    """The realtime loop's SCHED_FIFO priority where permitted, else 0 (with a note)."""
    wanted = options.mode == 'realtime' and options.rt_priority > 0
    if wanted and fifo_permitted(options.rt_priority):
        return options.rt_priority
    if wanted and options.progress is not None:
        options.progress.write(f'  note: SCHED_FIFO {options.rt_priority} not permitted here; '
                               'the plant and the controller run with normal scheduling\n')
    return 0


class _GraphRun:
    """The graph of one plan running: its processes, monitor and stop signals."""

    def __init__(self, plan: _Plan) -> None:
        self.plan = plan
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, Any] = {}
        self.monitor = RunMonitor(plan.domain.domain, plan.options.replace,
                                  notices=plan.notices)
        self.t0 = time.monotonic()
        self.cpu_start: dict[str, float] = {}
        self.cpu_end: dict[str, float] = {}
        self.first_step = 0
        self.wall_s = 0.0
        self.stops = StopSignals()
        self.commands = dict(plan.commands)
        # the plant takes no step until released: once the references are out (processes)
        # and, with view_wait, a Foxglove client reads (composed too)
        self.references_first = 'trajectory_generator' in plan.commands  # a user's: no report
        self.hold_plant = 'plant_simulator' in plan.commands and (
            plan.options.view_wait or (self.references_first and not plan.options.composed))
        if self.hold_plant:
            self.commands['plant_simulator'] = [*self.commands['plant_simulator'],
                                                '-p', 'hold_start:=true']
        if plan.options.composed:  # the package's nodes in one; the bridge, the user's apart
            ours = {n: c for n, c in self.commands.items() if n in NODES}
            others = {n: c for n, c in self.commands.items() if n not in NODES}
            self.commands = {'composed': composed_command(ours, plan.log_dir), **others}

    def run(self) -> None:
        """Start the graph, follow it to its end, drain the recorder; stop every process
        in order whatever happens (a stop signal ends the run quietly: see ``stops``)."""
        try:
            self._start()
            self._follow()
            self._drain()
        except Interrupted:
            pass  # the graph is stopped below, then the signal is reported
        except BringupError as err:
            # what the graph refused comes first: it is often why the run failed
            refused = self.monitor.refusal_report()
            if refused:
                raise BringupError(f'{refused}\n{err}') from err
            raise
        finally:
            self._stop()

    def check(self) -> None:
        """Raise if a process has ended or a stop signal came."""
        check_alive(self.procs, self.plan.log_dir)
        self.stops.check()

    def _start(self) -> None:
        """Start every process; the plant is held (hold_start) until the trajectory
        generator's first references are out: they wait for its readers to match (late
        joiners), and a plant stepping before them would count the wait as a late
        reference. It starts with the others (its start-up overlaps theirs) and is
        released then (with view_wait, once a Foxglove client reads a topic too)."""
        plan, opts = self.plan, self.plan.options
        start_nodes(self.commands, self.procs, self.logs, plan.log_dir, plan.env,
                    lambda node: None if opts.composed
                    else scheduling(node, opts.mode, plan.fifo_priority))
        if self.hold_plant:
            if self.references_first:
                wait_for_references(self.monitor, self.check, plan.log_dir, plan.limit_s)
            if opts.view_wait:
                plan.notices.write('  view: the run starts once a Foxglove client reads a '
                                   'topic (--view-wait)\n')
                plan.notices.flush()
                waited = time.monotonic()
                wait_for_viewer(self.monitor, self.check)
                self.t0 += time.monotonic() - waited  # not the run's time, nor in its bound
            self.monitor.release_plant(self.check, plan.limit_s)

    def _follow(self) -> None:
        """Follow the run to the plant's finish (the progress bar meanwhile)."""
        plan, monitor = self.plan, self.monitor
        progress = plan.options.progress
        while True:
            monitor.spin(0.05)
            self.stops.check()
            check_alive(self.procs, plan.log_dir)
            if not self.cpu_start and monitor.plant_steps > 0:
                self.cpu_start, self.first_step = cpu_s(self.procs), monitor.plant_steps
            if progress is not None:
                progress_bar(progress, monitor.sim_time_s, plan.duration_s)
            if monitor.finished:
                break
            if time.monotonic() - self.t0 > plan.limit_s:
                raise BringupError(f'the run did not finish within {plan.limit_s:.0f} s (sim '
                                   f'time {monitor.sim_time_s:.3f} s of {plan.duration_s:g} '
                                   f's); logs in {plan.log_dir}')
        if monitor.failure:
            raise BringupError(f'{monitor.failure}\n{monitor.describe()}\n'
                               f'  the bag holds the run up to there; logs in {plan.log_dir}')
        self.wall_s = time.monotonic() - self.t0
        if progress is not None and progress.isatty():
            progress_bar(progress, plan.duration_s, plan.duration_s)
            progress.write('\n')

    def _drain(self) -> None:
        """Wait until the recorder (niced, perhaps behind) has written every state, so that
        the plant's bounded wait for its readers' acknowledgements (ACK_WAIT_S) holds what
        is left; the sensors' backlog is drained when they stop."""
        monitor = self.monitor
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and monitor.recorded_states < monitor.plant_steps:
            monitor.spin(0.05)
            self.stops.check()
        self.cpu_end = cpu_s(self.procs)

    def _stop(self) -> None:
        """Stop the processes in order, then let go of everything the run held."""
        stop_graph(self.procs, self.plan.options.composed)
        self.stops.restore()
        for f in self.logs.values():
            f.close()
        self.monitor.close()
        self.plan.domain.release()
        self.plan.remove_temp_files()


def _checked_result(plan: _Plan, graph: _GraphRun) -> BringupResult:
    """The run's result once its bag is checked: one state per plant step (messages the
    nodes would refuse, as injected ones, are counted apart by the analysis), and in
    lockstep the command the plant applied at every step.

    Raises:
        BringupError: the bag is incomplete.
    """
    from ..analysis import run_metrics

    opts, bag_path = plan.options, plan.bag_path
    metrics = run_metrics(bag_path)  # a bag that cannot be read raises BagError here
    steps = plan.steps
    scen = plan.files.scenario
    if scen.is_program and scen.duration_s == 0.0:
        steps = _program_end_step(bag_path)
    strict = opts.mode == 'lockstep' if opts.check_counts is None else opts.check_counts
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
    cpu = {n: graph.cpu_end[n] - graph.cpu_start[n] for n in graph.cpu_end
           if n in graph.cpu_start}
    return BringupResult(bag_path=bag_path, steps=steps, wall_s=graph.wall_s,
                         summary=metrics, log_dir=plan.log_dir, cpu_s=cpu,
                         cpu_steps=steps - graph.first_step,
                         real_time_factor=graph.monitor.real_time_factor,
                         domain_id=plan.domain.domain)


def _program_end_step(bag_path: Path) -> int:
    """A program run's length in steps: the end its last nc/status gives (a feed override
    or hold moves it from the planned one).

    Raises:
        BringupError: the bag has no nc/status, or the last one is not the finish.
    """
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

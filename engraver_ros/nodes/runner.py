"""The body of every node's main(): start-up checks, the spin loop, the stop sequence, --help."""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import textwrap
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..core import ConfigError
from ..core.parameter_files import NODE_PARAMETERS
from .diagnostics import Diagnostics
from .parameters import check_overrides, check_params_files, params_files
from .readers import ACK_WAIT_S, wait_acknowledged

__all__ = [
    'PROFILE_ENV',
    'STOP_POLL_S',
    'NodeHooks',
    'Spin',
    'StopRequest',
    'WithHooks',
    'node_help',
    'run_node',
    'run_nodes',
    'serve_deadline',
]

#: ``spin(timeout_s)``: serve the executor's callbacks for up to ``timeout_s`` [s].
Spin = Callable[[float], None]


class NodeHooks(Protocol):
    """What the runner looks up on a node, by name; every member is optional.

    A node of this package that has any of them lists :data:`WithHooks` as a base, so that
    mypy checks them against these. Any node is run the same: the runner takes the
    members a node has, and for the others does what the defaults here do (nothing).
    """

    #: The node's status: published once more after the drains, its final counters.
    diagnostics: Diagnostics
    #: When ``on_deadline()`` is due [s, time.monotonic()], or None: nothing is due.
    deadline: float | None = None
    #: True once the node's run is over: the runner stops as on a signal.
    exit_requested: bool = False

    def on_deadline(self) -> None:
        """Run what was due at ``deadline`` and set the next one (or None)."""
        return None

    def on_stop_signal(self) -> None:
        """Note the first stop signal, inside the signal handler (keep it short)."""
        return None

    def drain(self, spin: Spin) -> object:
        """After a stop: work off what is queued, serving the executor by ``spin``."""
        return None

    def close(self) -> None:
        """Release what the node holds (the recorder's bag), before destroy_node."""
        return None


# The base a node lists to declare NodeHooks: the protocol for mypy, which checks the
# node's members against it; nothing at run time (a Protocol base, an ABC metaclass, made
# the nodes' callbacks slower).
if TYPE_CHECKING:
    WithHooks = NodeHooks
else:
    WithHooks = object


def _hook(node: Node, name: str) -> NodeHooks | None:
    """``node`` as NodeHooks if it has a callable member ``name`` (found by name), else None."""
    return cast(NodeHooks, node) if callable(getattr(node, name, None)) else None


def serve_deadline(node: Node, idle_s: float = 0.5) -> float:
    """Run a node's own wall-clock schedule, if it has one; return how long to wait [s].

    A node may keep ``deadline`` (``time.monotonic()`` seconds, or None) and
    ``on_deadline()`` (NodeHooks): this calls ``on_deadline()`` once the deadline has passed and
    returns the time left until the next one (at most ``idle_s``), for the executor to
    serve callbacks meanwhile: far less lateness than an rclpy timer's period jitter under
    the EventsExecutor (docs/graph.md, "Measured").
    """
    deadline = getattr(node, 'deadline', None)
    if deadline is not None and deadline <= time.monotonic():
        cast(NodeHooks, node).on_deadline()  # a node with a deadline has on_deadline
        deadline = getattr(node, 'deadline', None)
    if deadline is None:
        return idle_s
    return min(idle_s, max(0.0, deadline - time.monotonic()))


#: Longest time the executor waits between two looks at the stop request when idle [s].
STOP_POLL_S = 0.1


class StopRequest:
    """SIGINT and SIGTERM turned into a request to stop, seen by run_node's loop.

    The handlers only note the first signal: no KeyboardInterrupt inside a callback, no
    context shut down under a publishing node, and a second Ctrl-C while the node
    finalizes (the recorder's metadata dump) is ignored.
    """

    def __init__(self) -> None:
        """Install the handlers of SIGINT and SIGTERM (main thread only)."""
        #: the first signal received, or None
        self.signum: int | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    #: called once, in the signal handler, at the first signal (the recorder notes its
    #: count of messages there); set by run_node from the node's ``on_stop_signal``
    hook: Callable[[], None] | None = None

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum
            if self.hook is not None:
                self.hook()

    def request(self) -> None:
        """Stop as on a signal, without one (a node whose run is over asked for it)."""
        if self.signum is None:
            self.signum = 0

    @property
    def requested(self) -> bool:
        """Whether a stop signal came (or :meth:`request` was called)."""
        return self.signum is not None


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             events_executor: bool = True) -> int:
    """Initialize rclpy, build the node, spin until a stop signal; the body of every main().

    A parameter that is invalid (wrong type, out of range, unknown choice) or a machine
    description that is invalid ends the process with a one-line error naming the
    parameter and the parameter files, and exit code 2.

    SIGINT and SIGTERM (StopRequest; rclpy's own handlers are not installed) end the spin
    loop within STOP_POLL_S when idle; then the node's optional ``drain(spin)`` runs (the
    recorder reads until its subscriptions are quiet; ``spin(timeout_s)`` serves the
    executor), its optional ``close()``, and the node and rclpy are shut down: exit code 0,
    no traceback, in both modes. Signals after the first are ignored. A teardown that
    hangs ends the process (:data:`TEARDOWN_BOUND_S`).
    """
    return run_nodes([make_node], args, events_executor)


def run_nodes(makers: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              events_executor: bool = True, exits: bool | None = None) -> int:
    """:func:`run_node` for several nodes in one process, on one executor (composition).

    ``exits``: the process ends when this returns (None: when ``args`` is None, the
    process' own command line), so the teardown's bound stays set over its exit.

    The nodes are built in order; after a stop signal each node's ``drain`` runs in order
    (so list a node after those it records: the recorder last), then every node's final
    /diagnostics, the acknowledgement waits, and each ``close()``, in order.
    """
    argv = list(sys.argv if args is None else args)
    ros_args = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    if {'-h', '--help'} & set(argv[1:ros_args]):
        print('\n\n'.join(node_help(m) for m in makers))
        return 0
    try:  # a missing or bad file: one line, not rclpy.init's RCLError
        check_params_files(argv)
    except ConfigError as err:
        print(f'{argv[0].rsplit("/", 1)[-1]}: error: {err}', file=sys.stderr)
        return 2
    stop = StopRequest()  # before rclpy.init: a signal during start-up stops as well
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executor: Any = None
    try:
        try:
            for make_node in makers:
                nodes.append(make_node())
                check_overrides(nodes[-1])
        except (ParameterException, ConfigError, ValueError) as err:
            files = params_files(argv)
            where = f' (parameter files: {", ".join(files)})' if files else ''
            print(f'{argv[0].rsplit("/", 1)[-1]}: error: {_describe(err)}{where}',
                  file=sys.stderr)
            return 2
        executor = _executor(events_executor)
        spin = _spin_until_stop(nodes, stop, executor)
        _finish(nodes, stop, spin)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            closing = _hook(node, 'close')
            if closing is not None:
                closing.close()
        with _bounded_teardown(until_exit=args is None if exits is None else exits):
            # the executor lets go of the nodes' entities while they and the context are
            # alive; left to the garbage collector after rclpy's shutdown, its release of a
            # destroyed subscription's event handler once hung the teardown
            if executor is not None:
                for node in nodes:
                    executor.remove_node(node)
                executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


#: The process' standard error (a node's log): sys.stderr may be no file (a test's capture).
STDERR_FD = 2
#: How long the DDS teardown (the nodes destroyed, rclpy shut down) may take [s]: a
#: fraction of a second normally; past it the process is ended (:func:`_bounded_teardown`).
TEARDOWN_BOUND_S = 20


@contextmanager
def _bounded_teardown(until_exit: bool) -> Iterator[None]:
    """Bound the DDS teardown: past :data:`TEARDOWN_BOUND_S` every thread's Python stack
    goes to stderr (the node's log) and the kernel ends the process with SIGALRM, as
    bringup kills a node past its stop deadline; a node whose bringup died (stopped by
    the kernel's parent-death signal) has nobody else to end it. What the node wrote is
    closed before (its drains and ``close()`` run first). ``until_exit`` (a node process
    run from its command line): the bound stays set after the block, over the
    interpreter's own exit (the DDS library's last threads and destructors)."""
    faulthandler.dump_traceback_later(TEARDOWN_BOUND_S, exit=False, file=STDERR_FD)
    previous = signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(TEARDOWN_BOUND_S + 1)
    try:
        yield
    finally:
        if not until_exit:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
            faulthandler.cancel_dump_traceback_later()


def _executor(events_executor: bool) -> Any:
    """The executor of the process' nodes: rclpy's EventsExecutor, or if not
    ``events_executor`` its SingleThreadedExecutor."""
    if events_executor:
        # Several times SingleThreadedExecutor's message throughput (docs/graph.md). Its
        # spin() runs no timers in rclpy 7.1.x; spin_until_future_complete() with a
        # timeout does, and it stays in C++ between callbacks (unlike spin_once()).
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    return rclpy.executors.SingleThreadedExecutor()


def _spin_until_stop(nodes: Sequence[Node], stop: StopRequest, executor: Any) -> Spin:
    """Spin ``nodes`` on ``executor`` until a stop is requested; return the spin function."""
    hooked = [h for h in (_hook(node, 'on_stop_signal') for node in nodes) if h is not None]
    for node in nodes:
        executor.add_node(node)

    def on_stop() -> None:
        for h in hooked:
            h.on_stop_signal()

    stop.hook = on_stop if hooked else None
    # Everything built so far (rclpy, numpy, rosbags' type store, the node) lives as
    # long as the process: keep it out of the collector's full passes, which otherwise
    # stall a 1 kHz loop for tens of milliseconds.
    gc.collect()
    gc.freeze()
    never = Future()

    def spin(timeout_s: float) -> None:
        executor.spin_until_future_complete(never, timeout_sec=timeout_s)

    profile = _start_profile()
    while not stop.requested and rclpy.ok():
        spin(min(serve_deadline(node, idle_s=STOP_POLL_S) for node in nodes))
        if any(getattr(node, 'exit_requested', False) for node in nodes):
            stop.request()  # the node's run is over (the plant's exit_when_finished)
    if profile is not None:
        profile.disable()
        profile.dump_stats(str(Path(os.environ[PROFILE_ENV]) /
                               f'{nodes[-1].get_name()}_{os.getpid()}.prof'))
    return spin


def _finish(nodes: Sequence[Node], stop: StopRequest, spin: Spin) -> None:
    """After the spin loop: the drains, the final /diagnostics, the acknowledgement waits."""
    # a node that works off a backlog (the recorder, the sensors) drains it first, so
    # that what it publishes meanwhile is covered by the acknowledgement wait below
    for node in nodes:
        draining = _hook(node, 'drain')
        if stop.requested and draining is not None and rclpy.ok():
            draining.drain(spin)
    for node in nodes:
        final = getattr(node, 'diagnostics', None)
        if isinstance(final, Diagnostics) and rclpy.ok():
            # the final counters, for the recorder (it is stopped last); no spin after
            # it: callbacks served then would go on stepping past the final status (the
            # plant published 24 more states); wait_acknowledged below sees it delivered
            final.publish()
    for node in nodes:
        if stop.requested and rclpy.ok():
            late = wait_acknowledged(node, status=True)
            if late:
                # a reader in a process stopping at the same moment never acknowledges
                node.get_logger().info(f'not every reader acknowledged {", ".join(late)} '
                                       f'within {ACK_WAIT_S:g} s (readers that stopped at '
                                       'the same time never do)')


#: Environment variable naming a folder: each node process profiles its spin loop there
#: (cProfile on the thread's CPU time, one ``<node>_<pid>.prof`` per process; a tool for
#: finding where a step's CPU goes, ``python -m pstats`` reads the files).
PROFILE_ENV = 'ENGRAVER_PROFILE_DIR'


def _start_profile() -> Any:
    """A running cProfile.Profile on thread CPU time if PROFILE_ENV is set, else None."""
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    Path(os.environ[PROFILE_ENV]).mkdir(parents=True, exist_ok=True)
    profile = cProfile.Profile(time.thread_time)
    profile.enable()
    return profile


#: Which configuration files hold a namespace's parameters (their folder: config_dir()).
_FILES_OF = {
    'machine.': 'machine.yaml: the whole machine, every machine.* value (a file of only '
                'the values you change goes after it: --params-file machine.yaml '
                '--params-file yours.yaml)',
    'controller.': 'pd.yaml, pd_gravity.yaml or computed_torque.yaml: the law and its gains',
    'scenario.': 'paper_simulation.yaml, experiment_1kN.yaml or program.yaml: the '
                 'trajectory, disturbance and duration',
}


def node_help(make_node: Callable[[], Node]) -> str:
    """What a node's ``--help`` prints: what it does, its files and its parameters."""
    import functools
    import inspect

    while isinstance(make_node, functools.partial):
        make_node = make_node.func
    module = sys.modules.get(getattr(make_node, '__module__', ''), None)
    doc = (getattr(module, '__doc__', None) or '').strip()
    name = Path(inspect.getfile(make_node)).stem  # the module is the node's name
    params = sorted(NODE_PARAMETERS.get(name, ()))
    try:
        from ..paths import config_dir
        folder = str(config_dir())
    except FileNotFoundError as err:
        folder = str(err)
    lines = [f'usage: {name} [-h] [--ros-args [--params-file FILE]... [-p NAME:=VALUE]...]',
             '', doc, '', f'parameter files (in {folder}):']
    lines += [textwrap.fill(text, 88, initial_indent='  ', subsequent_indent='    ')
              for prefix, text in _FILES_OF.items() if any(p.startswith(prefix) for p in params)]
    if not any(p.startswith(tuple(_FILES_OF)) for p in params):
        lines.append('  none needed; every parameter has a default')
    lines += ['', 'parameters (docs/graph.md gives each one\'s meaning, unit and default):']
    groups: dict[str, list[str]] = {}
    for p in params:
        prefix = p.rsplit('.', 1)[0] + '.*' if '.' in p else ''
        groups.setdefault(prefix, []).append(p.rsplit('.', 1)[-1] if prefix else p)
    for prefix, names in groups.items():
        if prefix == 'machine.*':
            lines.append(f'  machine.*: {len(names)} values of the machine file')
        else:
            lines.append(textwrap.fill(f'{prefix + ": " if prefix else ""}{", ".join(names)}',
                                       88, initial_indent='  ', subsequent_indent='    '))
    return '\n'.join(lines)


def _describe(err: Exception) -> str:
    """One line for a start-up error; rclpy's parameter errors end with ': <name>'."""
    text = ' '.join(str(err).split())
    if isinstance(err, ParameterException):
        message, _, name = text.rpartition(': ')
        return f'parameter {name}: {message}'
    return text

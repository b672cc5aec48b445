"""The node processes of a bringup: their scheduling, start, stop, deaths and CPU times."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .commands import BRIDGE, NODES
from .errors import BringupError

__all__ = ['BACKGROUND', 'BACKGROUND_NICE', 'REALTIME_LOOP', 'check_alive', 'cpu_s', 'death',
           'fifo_permitted', 'scheduling', 'start_nodes', 'stop', 'stop_graph', 'tail']

#: The processes of a run by name (a node, ``user_<i>`` or ``composed``).
Processes = dict[str, subprocess.Popen[bytes]]

#: Nodes off the loop's critical path (lockstep: plant -> controller -> plant) run at a
#: lower CPU priority, so that on a small machine the loop is not kept waiting for a core.
#: In lockstep the references run ahead (and the loop waits for them if they are late); in
#: realtime they must keep up with the wall clock, so only the recorder and the sensors
#: are in the background there. The Foxglove bridge serves a person: in lockstep the loop
#: takes every free cycle, and a niced bridge starves (no answer, nothing shown); a
#: realtime loop leaves idle time, and the bridge yields to it.
BACKGROUND = {'lockstep': frozenset({'bag_recorder', 'sensor_node', 'inverse_kinematics',
                                     'trajectory_generator'}),
              'realtime': frozenset({'bag_recorder', 'sensor_node', BRIDGE})}

#: Niceness added to the background nodes.
BACKGROUND_NICE = 15

#: Realtime: the loop's processes get SCHED_FIFO ``rt_priority`` where permitted, minus
#: this; the reference chain stays at normal priority, as FIFO for it too starves the niced
#: recorder and sensors (docs/graph.md, "Real time").
REALTIME_LOOP = {'plant_simulator': 0, 'controller': 0}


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


def _background() -> None:
    os.nice(BACKGROUND_NICE)


def _realtime_loop(priority: int) -> Callable[[], None]:
    def apply() -> None:
        try:  # the whole process: its DDS threads are on the loop too
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            pass
    return apply


def scheduling(node: str, mode: str, fifo_priority: int) -> Callable[[], None] | None:
    """What a node's process runs before it starts (``preexec_fn``): niceness for the
    background nodes of ``mode``, SCHED_FIFO for the realtime loop when ``fifo_priority``
    is set (> 0: permitted), else nothing."""
    if node in BACKGROUND.get(mode, frozenset()):
        return _background
    if fifo_priority > 0 and node in REALTIME_LOOP:
        return _realtime_loop(max(1, fifo_priority - REALTIME_LOOP[node]))
    return None


#: prctl(2) option: the signal the kernel sends a process when its parent dies.
PR_SET_PDEATHSIG = 1


def _with_parent(parent: int, then: Callable[[], None] | None) -> Callable[[], None]:
    """A child's set-up (``preexec_fn``): SIGINT, a node's orderly stop (the recorder
    closes its bag), once ``parent`` dies, however it dies (a SIGKILLed bringup cannot
    stop its nodes; in their own sessions they would run on, orphans); then ``then``."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)

    def apply() -> None:
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGINT) != 0:
            os._exit(126)  # the node would outlive bringup: it does not start
        if os.getppid() != parent:  # bringup died before the prctl took effect
            os._exit(1)
        if then is not None:
            then()
    return apply


def start_nodes(commands: Mapping[str, list[str]], procs: Processes, logs: dict[str, Any],
                log_dir: Path, env: Mapping[str, str],
                preexec: Callable[[str], Callable[[], None] | None]) -> None:
    """Start every command as a process of its own session, its output to
    ``<log_dir>/<name>.log``, stopped (SIGINT) by the kernel if this process dies;
    ``procs`` and ``logs`` get each as it starts (the caller stops and closes them, also
    those started before a failure)."""
    for node in commands:
        logs[node] = open(log_dir / f'{node}.log', 'wb')
        procs[node] = subprocess.Popen(commands[node], stdout=logs[node],
                                       stderr=subprocess.STDOUT, env=env,
                                       # a terminal's Ctrl-C goes to bringup only,
                                       # which stops the graph in order
                                       start_new_session=True,
                                       preexec_fn=_with_parent(os.getpid(), preexec(node)))


def stop(procs: Processes, names: list[str], timeout_s: float, together: bool = False) -> None:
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


def stop_graph(procs: Processes, composed: bool) -> None:
    """Stop a run's processes in order: the plant first (sim time stops), then the user's
    nodes and the package's upstream of the recorder together, the Foxglove bridge (alone:
    the writers stopping before it have their acknowledgements from its readers at once),
    the recorder last. Composed: that process and the user's nodes together, then the
    bridge."""
    users = [n for n in procs if n.startswith('user_')]
    if composed:  # the composed process stops its plant first, its recorder last
        stop(procs, ['composed', *users], 30.0, together=True)
        stop(procs, [BRIDGE], 15.0)
        return
    stop(procs, ['plant_simulator'], 15.0)
    stop(procs, [*users, *[n for n in reversed(NODES)
                           if n not in ('plant_simulator', 'bag_recorder')]],
         15.0, together=True)
    stop(procs, [BRIDGE], 15.0)
    stop(procs, ['bag_recorder'], 20.0)


def death(node: str, returncode: int) -> str:
    """How a node's process ended: its exit code, or the signal that killed it."""
    if returncode < 0:
        try:
            return f'{node} was killed by {signal.Signals(-returncode).name}'
        except ValueError:
            return f'{node} was killed by signal {-returncode}'
    return f'{node} exited with code {returncode}'


def cpu_s(procs: Processes) -> dict[str, float]:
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


def check_alive(procs: Processes, log_dir: Path) -> None:
    """Raise BringupError naming the first started process that has ended, with its log's
    tail."""
    for node, proc in procs.items():
        if proc.poll() is not None:
            raise BringupError(f'{death(node, proc.returncode)}:\n'
                               f'{tail(log_dir / f"{node}.log")}')


def tail(path: Path, lines: int = 8) -> str:
    """The last ``lines`` lines of a log ('' when it cannot be read)."""
    try:
        return '\n'.join(path.read_text(errors='replace').splitlines()[-lines:])
    except OSError:
        return ''

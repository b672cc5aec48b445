"""pytest fixtures for integration tests against the emulated machine (a pytest plugin).

Installed with the package and registered under the ``pytest11`` entry point, so a test
file anywhere can use them without a conftest:

- ``ros_context``: a private, initialised rclpy Context and executor on a ROS domain of
  its own (:class:`RosContext`), shut down after the test.
- ``engraver_run``: a factory that runs the node graph (``engraver bringup``'s code path)
  with the user's own nodes in the loop and returns the bag, its metrics and the exit
  status (:class:`EngraverRun`).

docs/testing.md documents both, with a complete example test file.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

__all__ = ['EngraverRun', 'EngraverRunError', 'RosContext', 'engraver_run', 'ros_context',
           'spin_until', 'unique_domain']

#: ROS domains the fixtures take from (flock'ed against every bringup and test process
#: of this machine, as bringup picks its own): clear of bringup's automatic ones.
TEST_DOMAINS = range(1, 201)
#: How many domains one process holds at most: the newest (a test's graph is gone by the
#: time it has taken this many more).
HELD_DOMAINS = 8

#: The options of a run engraver_run sets itself (the test's folder, quiet, the user's
#: command lines from ``nodes``, the run's domain).
FIXTURE_OPTIONS = frozenset({'output_dir', 'progress', 'user_nodes', 'domain_id'})

_HELD: deque[Any] = deque()
_NEXT = itertools.count(os.getpid() % len(TEST_DOMAINS))


def unique_domain() -> int:
    """A ROS domain no other test or bringup of this machine holds, held by this process
    until it has taken HELD_DOMAINS more: two suites running at once never share one.

    Raises:
        RuntimeError: every domain of TEST_DOMAINS is held.
    """
    from .launcher.domains import DomainLock

    start = next(_NEXT)
    order = [TEST_DOMAINS[(start + i) % len(TEST_DOMAINS)] for i in range(len(TEST_DOMAINS))]
    lock = DomainLock.first_free(order)
    if lock is None:
        raise RuntimeError(f'every test ROS domain {TEST_DOMAINS.start}..'
                           f'{TEST_DOMAINS.stop - 1} is held by another process')
    _HELD.append(lock)
    while len(_HELD) > HELD_DOMAINS:
        _HELD.popleft().release()
    return lock.domain


def spin_until(executor: Any, predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout_s`` [s] passes, serving
    the wall-clock schedule of the package's nodes on it as their own processes do (the
    realtime plant ticks on a deadline, not an rclpy timer).

    Returns:
        Whether the predicate held (checked once more at the end).

    Raises:
        ValueError: ``timeout_s`` is negative.
    """
    from .nodes.runner import serve_deadline

    if timeout_s < 0:
        raise ValueError(f'timeout_s must be >= 0, got {timeout_s}')
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        wait = min((serve_deadline(n, 0.01) for n in executor.get_nodes()), default=0.01)
        executor.spin_once(timeout_sec=min(wait, max(0.0, deadline - time.monotonic())))
    return bool(predicate())


class RosContext:
    """A private rclpy Context and SingleThreadedExecutor on domain ``domain_id``.

    Attributes:
        context: the rclpy Context (pass it to every Node: ``Node(name, context=...)``).
        executor: a SingleThreadedExecutor on it.
        domain_id: its ROS domain.
    """

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._nodes: list[Any] = []

    def node(self, name: str, **kwargs: Any) -> Any:
        """A new rclpy Node on this context, added to the executor, destroyed at the end."""
        from rclpy.node import Node

        node = Node(name, context=self.context, **kwargs)
        self.add(node)
        return node

    def add(self, node: Any) -> Any:
        """Add a Node made on this context to the executor (destroyed at the end)."""
        self.executor.add_node(node)
        self._nodes.append(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        """Spin the executor until ``predicate()`` holds or ``timeout_s`` [s] passes
        (:func:`spin_until`: the package's nodes' wall-clock schedules are served).

        Returns:
            Whether the predicate held (checked once more at the end).
        """
        return spin_until(self.executor, predicate, timeout_s)

    def close(self) -> None:
        """Destroy the nodes, the executor and the context."""
        import rclpy

        for node in self._nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self._nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros_context() -> Iterator[RosContext]:
    """A private, initialised rclpy Context and executor on a domain of their own."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = RosContext(unique_domain())
    try:
        yield ctx
    finally:
        ctx.close()


@dataclass
class EngraverRun:
    """What one ``engraver_run`` produced."""

    bag: Path
    """Folder of the run's bag."""
    returncode: int
    """0, or the exit status ``engraver bringup`` gives that run (1: failed; 3: the IK
    rejected an unreachable reference; 130/143: interrupted), with ``check=False``."""
    metrics: dict[str, Any] = field(default_factory=dict)
    """What ``engraver analyze`` writes to metrics.json (empty when the run failed)."""
    log_dir: Path | None = None
    """The nodes' logs (``<node>.log``; the user's processes ``user_<i>.log``)."""
    error: str = ''
    """Why the run failed ('' when it did not)."""
    domain_id: int = 0
    """The ROS domain the graph ran on."""


class EngraverRunError(AssertionError):
    """A run through ``engraver_run`` failed: the message has bringup's error and the
    tail of every node's log."""


def _log_tails(log_dir: Path | None, lines: int = 6) -> str:
    if log_dir is None or not log_dir.is_dir():
        return ''
    out = []
    for log in sorted(log_dir.glob('*.log')):
        tail = log.read_text(errors='replace').splitlines()[-lines:]
        out.append(f'--- {log.name} (last {len(tail)} lines)\n' + '\n'.join(tail))
    return '\n'.join(out)


def _duration_file(scenario: str | None, program: str | None, duration_s: float,
                   folder: Path) -> Path:
    """A copy of the scenario file (as bringup would choose it) with ``duration_s``."""
    from .nc.run import PROGRAM_SCENARIO
    from .paths import config_file

    source = Path(config_file(scenario or (PROGRAM_SCENARIO if program is not None
                                          else 'paper_simulation.yaml')))
    data = yaml.safe_load(source.read_text(encoding='utf-8'))
    try:
        data['/**']['ros__parameters']['scenario']['duration_s'] = float(duration_s)
    except (KeyError, TypeError) as err:
        raise ValueError(f'duration_s: the scenario file {source} has no '
                         "'/**: ros__parameters: scenario:' section") from err
    target = folder / f'{source.stem}_{duration_s:g}s.yaml'
    target.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return target


def _spin_in_background(nodes: Sequence[type], domain: int) -> tuple[Any, Callable[[], None]]:
    """Instantiate each Node class on a context of ``domain`` and spin them in a thread;
    returns the context and a function that stops and destroys everything."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    made = []
    try:
        for cls in nodes:
            made.append(cls(context=context))
            executor.add_node(made[-1])
    except BaseException:
        for node in made:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        raise
    stop = threading.Event()

    def spin() -> None:
        try:
            while not stop.is_set() and context.ok():
                executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    thread = threading.Thread(target=spin, name='engraver_run user nodes', daemon=True)
    thread.start()

    def close() -> None:
        stop.set()
        thread.join(timeout=10.0)
        for node in made:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)

    return context, close


@pytest.fixture
def engraver_run(tmp_path: Path) -> Callable[..., EngraverRun]:
    """A factory that runs the node graph, as ``engraver bringup`` does, in ``tmp_path``.

    Call it with keyword arguments (all optional):

    - every option of :class:`~engraver_ros.launcher.BringupOptions` (``scenario``,
      ``program``, ``law``, ``machine``, ``params_files``, ``kinematics``, ``mode``,
      ``seed``, ``rate_hz``, ``timeout_s``, ...: as ``engraver bringup``'s options) but
      those the fixture sets itself (:data:`FIXTURE_OPTIONS`);
    - ``duration_s``: the scenario's duration [s] for this run;
    - ``replace``: nodes of the graph not to start (controller, inverse_kinematics,
      trajectory_generator, sensor_node): yours take their place;
    - ``nodes``: your nodes in the loop: each a command line (list of str, started as a
      process on the run's domain) or an rclpy Node subclass (instantiated here with
      ``context=`` a context on the run's domain and spun in a background thread);
    - ``check`` (default True): raise EngraverRunError when the run fails; False returns
      the failed run with its ``returncode``;
    - ``name``: the bag's folder name (default ``run_<n>``).
    """
    count = [0]

    def run(*, duration_s: float | None = None, nodes: Sequence[Sequence[str] | type] = (),
            check: bool = True, name: str | None = None, **options: Any) -> EngraverRun:
        from .analysis.report import analyze_bag
        from .launcher import BringupError, BringupOptions, bringup

        own = FIXTURE_OPTIONS & options.keys()
        if own:
            raise TypeError(f'engraver_run sets {", ".join(sorted(own))} itself')
        count[0] += 1
        name = name or f'run_{count[0]}'
        if duration_s is not None:
            if not duration_s > 0:
                raise ValueError(f'duration_s must be > 0, got {duration_s}')
            options['scenario'] = str(_duration_file(options.get('scenario'),
                                                     options.get('program'), duration_s,
                                                     tmp_path))
        argv_nodes = [list(n) for n in nodes if not isinstance(n, type)]
        class_nodes = [n for n in nodes if isinstance(n, type)]
        domain = unique_domain()
        run_options = BringupOptions(**options, output_dir=tmp_path, name=name, progress=None,
                                     user_nodes=argv_nodes, domain_id=domain)
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        close = None
        if class_nodes:
            _, close = _spin_in_background(class_nodes, domain)
        log_dir = tmp_path / '.logs' / name
        try:
            result = bringup(run_options)
        except BringupError as err:
            code = int(getattr(err, 'exit_code', 1))
            failed = EngraverRun(bag=tmp_path / name, returncode=code, log_dir=log_dir,
                                 error=str(err), domain_id=domain)
            if check:
                raise EngraverRunError(f'the run failed (exit status {code}): {err}\n'
                                       f'{_log_tails(log_dir)}') from err
            return failed
        finally:
            if close is not None:
                close()
        metrics = analyze_bag(result.bag_path, figures=False).metrics
        return EngraverRun(bag=result.bag_path, returncode=0, metrics=metrics,
                           log_dir=result.log_dir, domain_id=domain)

    return run

"""Following a run from bringup's process: the nodes' statuses on /diagnostics, the
plant's release, the trajectory generator's start, a Foxglove client's, and the progress
bar."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from .commands import BRIDGE, NODES
from .errors import BringupError

__all__ = ['RunMonitor', 'progress_bar', 'wait_for_references', 'wait_for_viewer']


class RunMonitor:
    """A small rclpy node in this process: follows /clock and the plant's status."""

    def __init__(self, domain_id: int, replaced: Sequence[str] = (),
                 notices: TextIO | None = None) -> None:
        """Follow the graph on ``domain_id``; a node's refusal of a message is written to
        ``notices`` as it is reported (None: not written)."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from ..analysis.faults import LEVEL_NAMES  # the analysis: not for launcher.dds alone

        self.level_names = LEVEL_NAMES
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
        #: every node's last status values: name -> key -> value
        self.values: dict[str, dict[str, str]] = {}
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
            level = self.level_names.get(int.from_bytes(status.level, 'little')
                                         if isinstance(status.level, bytes)
                                         else int(status.level), 'UNKNOWN')
            self.statuses[node] = (level, status.message)
            self.heard[node] = time.monotonic()
            self.values[node] = {kv.key: kv.value for kv in status.values}
            self._note_refusals(node, self.values[node])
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


def wait_for_references(monitor: RunMonitor, check: Callable[[], None], log_dir: Path,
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


def wait_for_viewer(monitor: RunMonitor, check: Callable[[], None]) -> None:
    """Wait, without a bound, until the Foxglove bridge reads a topic for a client and
    every topic it reads has matched its publishers (its status on /diagnostics).

    Args:
        check: Called while waiting (raises if a node died or a signal came).
    """
    while True:
        values = monitor.values.get(BRIDGE, {})
        if values.get('read_topics') and not values.get('read_topics_unmatched', 'unknown'):
            return
        check()
        monitor.spin(0.05)


def progress_bar(stream: TextIO, t: float, total: float) -> None:
    """A progress bar in sim time: redrawn in place on a terminal, else every 10 %."""
    tty = stream.isatty()
    tenth = int(10 * t / total) if total > 0 else 0
    if not tty:
        if tenth <= getattr(progress_bar, 'last', -1) and t < total:
            return
        progress_bar.last = tenth  # type: ignore[attr-defined]
    width = 30
    frac = min(max(t / total, 0.0), 1.0) if total > 0 else 0.0
    bar = '#' * int(frac * width)
    line = f'  sim time {t:7.3f} / {total:.3f} s [{bar:<{width}}] {frac * 100:5.1f} %'
    stream.write(f'\r{line}' if tty else f'{line}\n')
    stream.flush()

"""SIGINT and SIGTERM during a bringup: noted, so that the graph is stopped in order."""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import Any

from ..bag import BagError, read_summary
from .errors import BringupInterrupted

__all__ = ['Interrupted', 'StopSignals']


class Interrupted(Exception):
    """Raised in bringup's loops once a stop signal was noted (caught there)."""


class StopSignals:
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
        """Raise Interrupted once a signal was noted."""
        if self.signum is not None:
            raise Interrupted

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

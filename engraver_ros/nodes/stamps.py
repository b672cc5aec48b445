"""Stamps: sim time [ns] into message headers, and the gate of the stamps a reader accepts."""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time

from ..contract import NS_PER_S, BadMessage, step_of, step_stamp

__all__ = ['StampGate', 'set_stamp', 'to_time']


def to_time(stamp: int) -> Time:
    """builtin_interfaces/Time of ``stamp`` [ns]."""
    return Time(sec=stamp // NS_PER_S, nanosec=stamp % NS_PER_S)


class StampGate:
    """Which stamps a reader accepts: on the step grid, newer than the last accepted one,
    and at most ``window_s`` of sim time after it.

    A message outside is dropped without changing the reader's state: a stray stamp (one
    far in the future, a stale one, one between steps) can neither end control nor move
    the reader's notion of time. The first stamp is bounded by ``first_max_ns`` when set.
    """

    def __init__(self, topic: str, rate_hz: float, window_s: float,
                 first_max_ns: int | None = None) -> None:
        self.topic = topic
        self.rate_hz = rate_hz
        self.window_ns = round(window_s * NS_PER_S)
        self.first_max_ns = first_max_ns
        #: the newest accepted stamp [ns] (-1: none yet)
        self.last = -1

    def check(self, stamp: int, newest: int | None = None) -> None:
        """Raise BadMessage (reason off_grid, old_stamp or out_of_window) for a stamp that
        must be dropped; ``newest``: the stamp the window counts from (default: the last)."""
        if stamp < 0 or step_stamp(step_of(stamp, self.rate_hz), self.rate_hz) != stamp:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is not on the '
                             f'{self.rate_hz:g} Hz step grid', 'off_grid')
        if stamp <= self.last:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is not after {self.last} ns',
                             'old_stamp')
        base = self.last if newest is None else newest
        limit = base + self.window_ns if base >= 0 else self.first_max_ns
        if limit is not None and stamp > limit:
            raise BadMessage(f'{self.topic} stamp {stamp} ns is beyond the window: '
                             f'{self.window_ns * 1e-9:g} s after {max(base, 0)} ns',
                             'out_of_window')

    def accept(self, stamp: int) -> None:
        """Record ``stamp`` as the newest accepted."""
        self.last = stamp


def set_stamp(header: Any, stamp: int) -> None:
    """Stamp a message header with ``stamp`` [ns], in place."""
    header.stamp.sec = stamp // NS_PER_S
    header.stamp.nanosec = stamp % NS_PER_S


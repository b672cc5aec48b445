"""Loop-timing statistics for the realtime mode: latency percentiles, rate, missed periods."""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ['LoopStats']


class LoopStats:
    """Latencies [s] over a sliding window, the achieved rate, and missed periods."""

    def __init__(self, window: int = 5000) -> None:
        if window < 1:
            raise ValueError(f'window must be >= 1, got {window}')
        self.latencies: deque[float] = deque(maxlen=window)
        self.periods = 0
        self.missed = 0
        self.skipped = 0
        self._ticks: deque[float] = deque(maxlen=window)

    def tick(self, wall_s: float, fresh: bool) -> None:
        """Count one period at wall time ``wall_s`` [s]; ``fresh``: it had a new command."""
        self.periods += 1
        self.missed += 0 if fresh else 1
        self._ticks.append(wall_s)

    def skip(self, periods: int) -> None:
        """Count ``periods`` periods that passed without a step (the loop fell behind)."""
        self.periods += periods
        self.missed += periods
        self.skipped += periods

    def latency(self, seconds: float) -> None:
        """Record one command latency [s] (state published -> command received)."""
        self.latencies.append(seconds)

    def rate_hz(self) -> float:
        """Achieved period rate over the window [Hz] (0 before two ticks)."""
        if len(self._ticks) < 2 or self._ticks[-1] <= self._ticks[0]:
            return 0.0
        return (len(self._ticks) - 1) / (self._ticks[-1] - self._ticks[0])

    def summary(self) -> dict[str, float]:
        """p50, p99 and max latency [ms], rate [Hz], periods, missed periods (of which
        skipped: no step at all, the loop was late by a period or more) and their share."""
        lat = np.array(self.latencies) * 1e3 if self.latencies else np.zeros(1)
        return {
            'latency_p50_ms': float(np.percentile(lat, 50)),
            'latency_p99_ms': float(np.percentile(lat, 99)),
            'latency_max_ms': float(np.max(lat)),
            'achieved_rate_hz': self.rate_hz(),
            'periods': float(self.periods),
            'missed_periods': float(self.missed),
            'skipped_periods': float(self.skipped),
            'missed_fraction': self.missed / self.periods if self.periods else 0.0,
        }

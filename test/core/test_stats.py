"""Loop statistics of the realtime mode: percentiles, rate, missed and skipped periods."""

from __future__ import annotations

import pytest

from engraver_ros.core.stats import LoopStats


def test_periods_missed_and_skipped_add_up() -> None:
    stats = LoopStats()
    for k in range(10):
        stats.tick(k * 1e-3, fresh=k % 5 != 0)  # ticks 0 and 5 without a fresh command
    stats.skip(3)  # three periods without a step at all
    summary = stats.summary()
    assert summary['periods'] == 13
    assert summary['missed_periods'] == 5 and summary['skipped_periods'] == 3
    assert summary['missed_fraction'] == pytest.approx(5 / 13)
    assert summary['achieved_rate_hz'] == pytest.approx(1000.0)


def test_latency_percentiles_in_milliseconds() -> None:
    stats = LoopStats()
    for k in range(1, 101):
        stats.latency(k * 1e-4)  # 0.1 .. 10 ms
    summary = stats.summary()
    assert summary['latency_p50_ms'] == pytest.approx(5.05)
    assert summary['latency_p99_ms'] == pytest.approx(9.901)
    assert summary['latency_max_ms'] == pytest.approx(10.0)


def test_window_must_be_positive() -> None:
    with pytest.raises(ValueError, match='window must be >= 1, got 0'):
        LoopStats(window=0)

"""Trajectories and disturbances: analytic derivatives, closed forms, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core import (
    Circle,
    Hold,
    Line,
    NoDisturbance,
    Pulse,
    Sinusoid,
    SmoothStart,
    Step,
    UniformRandom,
    make_disturbance,
    make_trajectory,
)


def check_derivatives(traj, times, h: float = 1e-5, atol: float = 1e-6) -> None:
    """Velocity and acceleration against central differences of the position."""
    for t in times:
        s = traj.sample(t)
        p_plus, p_minus = traj.sample(t + h).position, traj.sample(t - h).position
        np.testing.assert_allclose(s.velocity, (p_plus - p_minus) / (2 * h), atol=atol)
        v_plus, v_minus = traj.sample(t + h).velocity, traj.sample(t - h).velocity
        np.testing.assert_allclose(s.acceleration, (v_plus - v_minus) / (2 * h), atol=atol * 10)


def test_circle_is_the_papers() -> None:
    c = Circle(radius_m=0.1, period_s=7.0, center_m=(0.0, 0.0, -0.5))
    for t in np.linspace(0.0, 7.0, 15):
        p = c.sample(t).position
        assert p[0] == pytest.approx(0.1 * math.sin(2 * math.pi * t / 7.0), abs=1e-15)
        assert p[1] == pytest.approx(0.1 * math.cos(2 * math.pi * t / 7.0), abs=1e-15)
        assert p[2] == -0.5
    np.testing.assert_allclose(c.start(), [0.0, 0.1, -0.5], atol=1e-15)
    speed = np.linalg.norm(c.sample(1.3).velocity)
    assert speed == pytest.approx(2 * math.pi * 0.1 / 7.0)
    check_derivatives(c, np.linspace(0.1, 6.9, 9))


def test_line_constant_feed() -> None:
    line = Line([0.0, 0.0, -0.5], [0.1, 0.0, -0.5], feed_m_s=0.02)
    assert line.duration_s == pytest.approx(5.0)
    np.testing.assert_allclose(line.sample(2.0).position, [0.04, 0.0, -0.5])
    np.testing.assert_allclose(line.sample(2.0).velocity, [0.02, 0.0, 0.0])
    np.testing.assert_allclose(line.sample(9.0).position, [0.1, 0.0, -0.5])
    np.testing.assert_allclose(line.sample(9.0).velocity, 0.0)


def test_line_trapezoid_and_triangle() -> None:
    trap = Line([0.0, 0.0, -0.5], [0.0, 0.1, -0.5], feed_m_s=0.02, accel_m_s2=0.1)
    # ramps of 0.2 s each covering 2 mm, cruise 4.8 s
    assert trap.duration_s == pytest.approx(0.2 + 4.8 + 0.2)
    assert np.linalg.norm(trap.sample(0.1).velocity) == pytest.approx(0.01)
    assert trap.sample(5.2).position[1] == pytest.approx(0.1)
    check_derivatives(trap, [0.05, 0.15, 1.0, 3.0, 5.05, 5.15], atol=1e-7)
    tri = Line([0.0, 0.0, -0.5], [0.001, 0.0, -0.5], feed_m_s=0.02, accel_m_s2=0.1)
    peak = math.sqrt(0.001 * 0.1)
    assert tri.duration_s == pytest.approx(2 * peak / 0.1)
    assert np.linalg.norm(tri.sample(peak / 0.1).velocity) == pytest.approx(peak)
    delayed = Line([0.0, 0.0, -0.5], [0.1, 0.0, -0.5], feed_m_s=0.02, start_time_s=1.0)
    np.testing.assert_allclose(delayed.sample(0.5).position, [0.0, 0.0, -0.5])


def test_smooth_start_blends_without_jumps() -> None:
    start = np.array([0.0, 0.0, -0.5])
    smooth = SmoothStart(Circle(), start, ramp_s=1.0)
    s0 = smooth.sample(0.0)
    np.testing.assert_allclose(s0.position, start)
    np.testing.assert_allclose(s0.velocity, 0.0, atol=1e-15)
    np.testing.assert_allclose(s0.acceleration, 0.0, atol=1e-15)
    after = smooth.sample(1.5)
    np.testing.assert_allclose(after.position, Circle().sample(1.5).position)
    check_derivatives(smooth, [0.1, 0.5, 0.9, 1.2], atol=1e-7)
    # continuity at the ramp's end
    for attr in ('position', 'velocity', 'acceleration'):
        np.testing.assert_allclose(getattr(smooth.sample(1.0 - 1e-9), attr),
                                   getattr(Circle().sample(1.0), attr), atol=1e-6)


def test_hold_and_negative_time() -> None:
    h = Hold([0.01, 0.02, -0.5])
    np.testing.assert_allclose(h.sample(3.0).position, [0.01, 0.02, -0.5])
    before = Circle().sample(-1.0)
    np.testing.assert_allclose(before.position, Circle().start())
    np.testing.assert_allclose(before.velocity, 0.0)


def test_make_trajectory() -> None:
    c = make_trajectory({'type': 'circle', 'radius_m': 0.05})
    assert isinstance(c, Circle) and c.radius_m == 0.05
    s = make_trajectory({'type': 'hold', 'point_m': [0, 0, -0.5], 'ramp_s': 0.5},
                        start_m=[0.0, 0.0, -0.4])
    assert isinstance(s, SmoothStart)
    with pytest.raises(ValueError, match='trajectory.type must be one of circle, line, hold'):
        make_trajectory({'type': 'spiral'})
    with pytest.raises(ValueError, match='trajectory.speed is not an argument of circle'):
        make_trajectory({'type': 'circle', 'speed': 1.0})
    with pytest.raises(ValueError, match='needs the start position'):
        make_trajectory({'type': 'circle', 'ramp_s': 1.0})
    with pytest.raises(ValueError, match='radius_m must be finite and > 0'):
        make_trajectory({'type': 'circle', 'radius_m': -0.1})
    with pytest.raises(ValueError, match='end_m must differ from start_m'):
        Line([0, 0, -0.5], [0, 0, -0.5])
    with pytest.raises(ValueError, match='t must be finite'):
        Circle().sample(math.nan)


def test_uniform_random_is_seeded_and_bounded() -> None:
    a = UniformRandom(0.0, 1000.0, direction=(0.0, 2.0, 0.0), hold_s=0.1, seed=7)
    b = UniformRandom(0.0, 1000.0, direction=(0.0, 1.0, 0.0), hold_s=0.1, seed=7)
    c = UniformRandom(0.0, 1000.0, direction=(0.0, 1.0, 0.0), hold_s=0.1, seed=8)
    times = np.arange(700) / 100.0
    fa = np.array([a.force(t) for t in times])
    # order of calls does not matter: random access by draw index
    fb = np.array([b.force(t) for t in times[::-1]])[::-1]
    np.testing.assert_array_equal(fa, fb)
    assert not np.array_equal(fa, np.array([c.force(t) for t in times]))
    np.testing.assert_array_equal(fa[:, [0, 2]], 0.0)
    mags = fa[:, 1]
    assert mags.min() >= 0.0 and mags.max() <= 1000.0
    # held for 0.1 s: 70 distinct draws, each exactly 10 samples long (t = k / 100 s)
    assert len(np.unique(mags)) == 70
    changes = np.flatnonzero(np.diff(mags)) + 1
    np.testing.assert_array_equal(changes, np.arange(10, 700, 10))
    draws = np.array([a.magnitude(k) for k in range(4000)])
    assert draws.mean() == pytest.approx(500.0, abs=15.0)  # 4 sigma of a uniform mean
    assert draws.std() == pytest.approx(1000.0 / math.sqrt(12.0), rel=0.05)


def test_step_pulse_sinusoid() -> None:
    step = Step(1500.0, (1.0, 1.0, 0.0), start_s=1.0)
    np.testing.assert_allclose(step.force(0.999), 0.0)
    np.testing.assert_allclose(step.force(1.0), 1500.0 / math.sqrt(2) * np.array([1, 1, 0]))
    pulse = Pulse(2500.0, (0.0, 1.0, 0.0), start_s=2.0, duration_s=0.1)
    assert pulse.end_s == pytest.approx(2.1)
    assert pulse.force(2.05)[1] == 2500.0
    assert pulse.force(2.1)[1] == 0.0 and pulse.force(1.99)[1] == 0.0
    assert pulse.active(2.0) and not pulse.active(3.0)
    sine = Sinusoid(amplitude_n=100.0, frequency_hz=2.0, offset_n=10.0, start_s=0.5)
    assert sine.force(0.5 + 0.125)[0] == pytest.approx(110.0)
    assert sine.force(0.4)[0] == 0.0
    assert not NoDisturbance().active(1.0)
    np.testing.assert_array_equal(step.force(-1.0), 0.0)


def test_make_disturbance_and_errors() -> None:
    d = make_disturbance({'type': 'pulse', 'magnitude_n': 1000.0, 'direction': [0, 1, 0],
                          'start_s': 2.0, 'duration_s': 0.1})
    assert isinstance(d, Pulse)
    assert isinstance(make_disturbance({'type': 'none'}), NoDisturbance)
    with pytest.raises(ValueError, match='disturbance.type must be one of'):
        make_disturbance({'type': 'gust'})
    with pytest.raises(ValueError, match='disturbance.width is not an argument of pulse'):
        make_disturbance({'type': 'pulse', 'width': 1.0})
    with pytest.raises(ValueError, match='direction must be a non-zero vector'):
        Step(direction=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r'max_n \(1.0\) must be >= min_n \(2.0\)'):
        UniformRandom(min_n=2.0, max_n=1.0)
    with pytest.raises(ValueError, match='seed must be a non-negative integer'):
        UniformRandom(seed=-1)
    with pytest.raises(ValueError, match='hold_s must be finite and > 0'):
        UniformRandom(hold_s=0.0)
    with pytest.raises(ValueError, match='duration_s'):
        Pulse(duration_s=-0.1)

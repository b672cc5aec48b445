"""Seeded, reproducible disturbance forces at the tool tip (base_link, newtons)."""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .validate import FloatArray, finite_float, positive, typed_spec, vec3

__all__ = [
    'Disturbance',
    'NoDisturbance',
    'Pulse',
    'Sinusoid',
    'Step',
    'UniformRandom',
    'make_disturbance',
]


def _direction(value: Any) -> FloatArray:
    d = vec3(value, 'direction')
    norm = float(np.linalg.norm(d))
    if norm == 0.0:
        raise ValueError('direction must be a non-zero vector')
    return d / norm


class Disturbance(abc.ABC):
    """A force on the tool tip as a function of sim time: the same t gives the same force."""

    kind: str = ''

    def force(self, t: float) -> FloatArray:
        """Tip force at time ``t`` [s], base_link [N]; zero before t = 0."""
        ts = finite_float(t, 't')
        return np.zeros(3) if ts < 0.0 else self._force(ts)

    @abc.abstractmethod
    def _force(self, t: float) -> FloatArray:
        """Force at t >= 0 [N]."""

    def active(self, t: float) -> bool:
        """Whether the disturbance is non-zero at ``t``."""
        return bool(np.any(self.force(t) != 0.0))


class NoDisturbance(Disturbance):
    """No force."""

    kind = 'none'

    def _force(self, t: float) -> FloatArray:
        return np.zeros(3)


class UniformRandom(Disturbance):
    """Magnitude uniform in [min_n, max_n] along ``direction``, redrawn every ``hold_s``.

    The paper's "random interference 0..1000": Simulink's Uniform Random Number block
    holds each draw for its sample time (0.1 s by default). Draw k (for t in
    [k hold_s, (k+1) hold_s)) comes from a generator seeded with (seed, k), so any
    node can compute the force at any time without replaying the sequence.
    """

    kind = 'uniform_random'

    def __init__(self, min_n: float = 0.0, max_n: float = 1000.0,
                 direction: Any = (1.0, 0.0, 0.0), hold_s: float = 0.1, seed: int = 0) -> None:
        self.min_n = finite_float(min_n, 'min_n')
        self.max_n = finite_float(max_n, 'max_n')
        if self.max_n < self.min_n:
            raise ValueError(f'max_n ({self.max_n}) must be >= min_n ({self.min_n})')
        self.direction = _direction(direction)
        self.hold_s = positive(hold_s, 'hold_s')
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f'seed must be a non-negative integer, got {seed!r}')
        self.seed = int(seed)
        self._cache: tuple[int, float] = (-1, 0.0)

    def magnitude(self, index: int) -> float:
        """Magnitude of draw ``index`` [N]."""
        if self._cache[0] != index:
            rng = np.random.default_rng([self.seed, index])
            self._cache = (index, float(rng.uniform(self.min_n, self.max_n)))
        return self._cache[1]

    def _force(self, t: float) -> FloatArray:
        # The allowance keeps t = k hold_s (computed as k / rate) in draw k despite round-off.
        return self.magnitude(math.floor(t / self.hold_s + 1.0e-9)) * self.direction


class Step(Disturbance):
    """A constant force of ``magnitude_n`` along ``direction`` from ``start_s`` on."""

    kind = 'step'

    def __init__(self, magnitude_n: float = 1000.0, direction: Any = (1.0, 0.0, 0.0),
                 start_s: float = 1.0) -> None:
        self.magnitude_n = finite_float(magnitude_n, 'magnitude_n')
        self.direction = _direction(direction)
        self.start_s = positive(start_s, 'start_s', allow_zero=True)

    def _force(self, t: float) -> FloatArray:
        return self.magnitude_n * self.direction if t >= self.start_s else np.zeros(3)


class Pulse(Step):
    """A rectangular pulse: ``magnitude_n`` along ``direction`` from start_s for duration_s."""

    kind = 'pulse'

    def __init__(self, magnitude_n: float = 1000.0, direction: Any = (1.0, 0.0, 0.0),
                 start_s: float = 1.0, duration_s: float = 0.1) -> None:
        super().__init__(magnitude_n, direction, start_s)
        self.duration_s = positive(duration_s, 'duration_s')

    @property
    def end_s(self) -> float:
        """Time the pulse ends [s]."""
        return self.start_s + self.duration_s

    def _force(self, t: float) -> FloatArray:
        if self.start_s <= t < self.end_s:
            return self.magnitude_n * self.direction
        return np.zeros(3)


class Sinusoid(Disturbance):
    """offset_n + amplitude_n sin(2 pi f (t - start_s) + phase_rad) along ``direction``."""

    kind = 'sinusoid'

    def __init__(self, amplitude_n: float = 100.0, frequency_hz: float = 1.0,
                 direction: Any = (1.0, 0.0, 0.0), phase_rad: float = 0.0,
                 offset_n: float = 0.0, start_s: float = 0.0) -> None:
        self.amplitude_n = finite_float(amplitude_n, 'amplitude_n')
        self.frequency_hz = positive(frequency_hz, 'frequency_hz')
        self.direction = _direction(direction)
        self.phase_rad = finite_float(phase_rad, 'phase_rad')
        self.offset_n = finite_float(offset_n, 'offset_n')
        self.start_s = positive(start_s, 'start_s', allow_zero=True)

    def _force(self, t: float) -> FloatArray:
        if t < self.start_s:
            return np.zeros(3)
        arg = 2.0 * math.pi * self.frequency_hz * (t - self.start_s) + self.phase_rad
        return (self.offset_n + self.amplitude_n * math.sin(arg)) * self.direction


_KINDS: dict[str, tuple[type[Disturbance], tuple[str, ...]]] = {
    'none': (NoDisturbance, ()),
    'uniform_random': (UniformRandom, ('min_n', 'max_n', 'direction', 'hold_s', 'seed')),
    'step': (Step, ('magnitude_n', 'direction', 'start_s')),
    'pulse': (Pulse, ('magnitude_n', 'direction', 'start_s', 'duration_s')),
    'sinusoid': (Sinusoid, ('amplitude_n', 'frequency_hz', 'direction', 'phase_rad',
                            'offset_n', 'start_s')),
}


def make_disturbance(spec: Mapping[str, Any]) -> Disturbance:
    """Build a disturbance from a mapping such as a scenario file's ``disturbance`` section.

    Args:
        spec: ``type`` (none, uniform_random, step, pulse, sinusoid) and that type's
            arguments by name.

    Raises:
        ValueError: unknown type or argument name, or a bad value (named).
    """
    cls, args, _ = typed_spec(spec, 'disturbance', _KINDS)
    return cls(**args)

"""Instrument channels of the test system: tension sensors on the rods, a displacement sensor.

The paper's experiment (section 6) reads each rod's axial force with a tension sensor and
the tool tip's deviation with a displacement sensor. A :class:`SensorChannel` turns a true
value into a reading: an offset (bias), additive Gaussian noise and quantization to the
instrument's resolution. The noise comes from a generator seeded with (seed, stream), so
the same seed gives the same readings run after run, and distinct streams (one per
channel) give independent noise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .validate import FloatArray, finite_float, positive

__all__ = ['DECIMATION_TOLERANCE', 'SensorChannel', 'decimation']

#: How far the rate ratio may be from an integer and still count as one.
DECIMATION_TOLERANCE = 1.0e-9


def _non_negative_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f'{name} must be a non-negative integer, got {value!r}')
    return int(value)


class SensorChannel:
    """One instrument channel: reading = quantize(value + bias + N(0, noise_std)).

    Quantization rounds to the nearest multiple of ``resolution`` (halves round up, towards
    +inf, as a mid-tread converter does); a resolution of 0 is an ideal, continuous channel.
    A channel with no noise and no resolution returns ``value + bias`` exactly.

    Args:
        noise_std: standard deviation of the additive Gaussian noise (>= 0), in the
            measured quantity's unit.
        bias: constant offset added to every reading (finite), same unit.
        resolution: quantization step (>= 0; 0 = ideal), same unit.
        seed: non-negative integer seeding the noise.
        stream: non-negative integer telling this channel's noise from the other channels'
            of the same seed.

    Raises:
        ValueError: an argument is out of range (the message names it).
    """

    def __init__(self, noise_std: float = 0.0, bias: float = 0.0, resolution: float = 0.0,
                 seed: int = 0, stream: int = 0) -> None:
        self.noise_std = positive(noise_std, 'noise_std', allow_zero=True)
        self.bias = finite_float(bias, 'bias')
        self.resolution = positive(resolution, 'resolution', allow_zero=True)
        self.seed = _non_negative_int(seed, 'seed')
        self.stream = _non_negative_int(stream, 'stream')
        self._rng = np.random.default_rng([self.seed, self.stream])

    @property
    def ideal(self) -> bool:
        """Whether the channel adds neither noise nor quantization (bias may be non-zero)."""
        return self.noise_std == 0.0 and self.resolution == 0.0

    def measure(self, value: Any) -> FloatArray:
        """The reading of ``value`` (a scalar or an array; one noise draw per element).

        Raises:
            ValueError: ``value`` is not numeric.
        """
        try:
            x = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f'value must be numeric, got {value!r}') from err
        out = x + self.bias
        if self.noise_std > 0.0:
            out = out + self._rng.normal(0.0, self.noise_std, x.shape)
        if self.resolution > 0.0:
            out = np.floor(out / self.resolution + 0.5) * self.resolution
        return np.asarray(out, dtype=np.float64)

    def read(self, value: float) -> float:
        """The reading of one scalar ``value``: :meth:`measure` without numpy's overhead.

        It draws from the same noise sequence as :meth:`measure` (one draw per call), so a
        channel may mix both; meant for per-message use in the nodes.
        """
        out = value + self.bias
        if self.noise_std > 0.0:
            out += float(self._rng.normal(0.0, self.noise_std))
        if self.resolution > 0.0:
            out = math.floor(out / self.resolution + 0.5) * self.resolution
        return float(out)

    def reset(self) -> None:
        """Restart the noise sequence from the beginning."""
        self._rng = np.random.default_rng([self.seed, self.stream])

    def __repr__(self) -> str:
        return (f'SensorChannel(noise_std={self.noise_std!r}, bias={self.bias!r}, '
                f'resolution={self.resolution!r}, seed={self.seed!r}, stream={self.stream!r})')


def decimation(plant_rate_hz: float, sensor_rate_hz: float) -> int:
    """How many plant samples make one sensor sample: plant_rate_hz / sensor_rate_hz.

    Raises:
        ValueError: a rate is not finite and > 0, the sensor rate exceeds the plant rate,
            or it does not divide it (the ratio is more than 1e-9 from an integer).
    """
    plant = positive(plant_rate_hz, 'plant_rate_hz')
    sensor = positive(sensor_rate_hz, 'sensor_rate_hz')
    ratio = plant / sensor
    if ratio < 1.0 - DECIMATION_TOLERANCE:
        raise ValueError(f'sensor_rate_hz ({sensor:g} Hz) must not exceed plant_rate_hz '
                         f'({plant:g} Hz)')
    n = round(ratio)
    if abs(ratio - n) > DECIMATION_TOLERANCE:
        raise ValueError(f'sensor_rate_hz ({sensor:g} Hz) must divide plant_rate_hz '
                         f'({plant:g} Hz): their ratio is {ratio:.6g}, not an integer')
    return int(n)

"""InterpreterConfig: the machine and set-up a program is read against, and the units."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    'ARC_RADIUS_TOLERANCE_MM',
    'DEFAULT_CONFIG',
    'DEG_RAD',
    'INCH_M',
    'MACHINE_AXES',
    'MM_M',
    'ZERO_LENGTH_M',
    'InterpreterConfig',
]

Vec3 = tuple[float, float, float]

#: Largest difference between an arc's start and end radii (and how far an R arc's chord
#: may exceed 2|R|), LinuxCNC's; in mm whatever the program's units.
ARC_RADIUS_TOLERANCE_MM = 0.028
#: Moves shorter than this (and in-plane arc chords, for full circles) count as none [m].
ZERO_LENGTH_M = 1e-12
#: A millimetre and an inch [m]; a degree [rad].
MM_M = 0.001
INCH_M = 0.0254
DEG_RAD = math.pi / 180.0
#: The axis letters of RS-274/NGC.
MACHINE_AXES = 'XYZABCUVW'


def _finite3(name: str, value: tuple[float, ...]) -> None:
    if len(value) != 3 or not all(math.isfinite(v) for v in value):
        raise ValueError(f'{name} must be three finite numbers, got {value!r}')


@dataclass(frozen=True)
class InterpreterConfig:
    """The machine and set-up a program is read against (SI units)."""

    start_m: Vec3 = (0.0, 0.0, -0.5)
    """The controlled point before the program (base_link) [m]."""
    work_offset_m: Vec3 = (0.0, 0.0, -0.5)
    """G54: program zero in base_link [m]."""
    tool_offsets_m: tuple[float, ...] = ()
    """Tool table: each tool's length offset; G43 H n applies tool n's along +Z [m]."""
    tool_numbers: tuple[int, ...] = ()
    """The tools' numbers, one per offset; empty: the tools are numbered 1, 2, ..."""
    tolerance_m: float = 5e-5
    """G64 without P: the path tolerance [m]."""
    axes: str = 'XYZ'
    """The machine's axis letters; other axis words are errors. 'XYZAB' reads A and B
    words (the tool's tilts, tcp kinematics); C, U, V, W are not supported."""
    start_tilt_rad: tuple[float, float] = (0.0, 0.0)
    """The tool's tilts (alpha, beta) = (A, B) before the program [rad]."""
    tilt_max_rad: float | None = None
    """Largest |A| and |B| [rad] (the machine's tilt_max_rad); None: not checked here."""

    def __post_init__(self) -> None:
        _finite3('start_m', self.start_m)
        _finite3('work_offset_m', self.work_offset_m)
        if self.tool_numbers and len(self.tool_numbers) != len(self.tool_offsets_m):
            raise ValueError(f'tool_numbers has {len(self.tool_numbers)} entries, '
                             f'tool_offsets_m {len(self.tool_offsets_m)}: one per tool')
        if not all(math.isfinite(v) for v in self.tool_offsets_m):
            raise ValueError(f'tool_offsets_m must be finite, got {self.tool_offsets_m!r}')
        if not (math.isfinite(self.tolerance_m) and self.tolerance_m >= 0.0):
            raise ValueError(f'tolerance_m must be finite and >= 0, got {self.tolerance_m!r}')
        if (not self.axes or any(a not in MACHINE_AXES for a in self.axes)
                or len(set(self.axes)) != len(self.axes)):
            raise ValueError(f'axes must be distinct letters of {MACHINE_AXES}, got {self.axes!r}')
        if len(self.start_tilt_rad) != 2 or not all(math.isfinite(v)
                                                    for v in self.start_tilt_rad):
            raise ValueError(f'start_tilt_rad must be two finite numbers, got '
                             f'{self.start_tilt_rad!r}')
        if self.tilt_max_rad is not None and not (math.isfinite(self.tilt_max_rad)
                                                  and self.tilt_max_rad > 0.0):
            raise ValueError(f'tilt_max_rad must be finite and > 0, got {self.tilt_max_rad!r}')


DEFAULT_CONFIG = InterpreterConfig()

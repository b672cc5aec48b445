"""The plant's scenario: disturbance and workpiece parameters, the program run and its cut."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from ..core import Disturbance, MachineParams, make_disturbance
from ..core.cutter import CutRun
from ..core.params import ConfigError
from ..core.workpiece import WORKPIECE_DOCS, WORKPIECE_KEYS, WorkpieceSpec, workpiece_spec
from ..nc.run import cut_run, load_program_run
from .parameters import declare, declare_typed_section

__all__ = ['DISTURBANCE_PARAMETERS', 'declare_disturbance', 'declare_disturbance_spec',
           'declare_workpiece', 'program_cut']

#: scenario.disturbance.* parameters: name -> (default, description).
DISTURBANCE_PARAMETERS: dict[str, tuple[Any, str]] = {
    'type': ('none', 'disturbance: none, uniform_random, step, pulse or sinusoid'),
    'min_n': (0.0, 'uniform_random: smallest magnitude [N]'),
    'max_n': (1000.0, 'uniform_random: largest magnitude [N]'),
    'hold_s': (0.1, 'uniform_random: time each draw is held [s]'),
    'seed': (0, 'uniform_random: generator seed'),
    'direction': ([1.0, 0.0, 0.0], 'force direction, base_link axes (normalized)'),
    'magnitude_n': (1000.0, 'step, pulse: force magnitude [N]'),
    'start_s': (1.0, 'step, pulse, sinusoid: start time [s]'),
    'duration_s': (0.1, 'pulse: duration [s]'),
    'amplitude_n': (100.0, 'sinusoid: amplitude [N]'),
    'frequency_hz': (1.0, 'sinusoid: frequency [Hz]'),
    'phase_rad': (0.0, 'sinusoid: phase [rad]'),
    'offset_n': (0.0, 'sinusoid: offset [N]'),
}

_ARGS = {'none': (), 'uniform_random': ('min_n', 'max_n', 'direction', 'hold_s', 'seed'),
         'step': ('magnitude_n', 'direction', 'start_s'),
         'pulse': ('magnitude_n', 'direction', 'start_s', 'duration_s'),
         'sinusoid': ('amplitude_n', 'frequency_hz', 'direction', 'phase_rad', 'offset_n',
                      'start_s')}


def declare_disturbance_spec(node: Node) -> dict[str, Any]:
    """Declare ``scenario.disturbance.*`` (read-only); return the spec (type and its
    arguments) that make_disturbance builds from."""
    return declare_typed_section(node, 'scenario.disturbance', DISTURBANCE_PARAMETERS, _ARGS)


def declare_workpiece(node: Node) -> dict[str, Any]:
    """Declare ``scenario.workpiece.*`` (read-only); return the keys the files gave (see
    :func:`.core.workpiece.workpiece_spec`; the defaults are WorkpieceSpec's own)."""
    given = {}
    for key, default in WORKPIECE_KEYS.items():
        value = declare(node, f'scenario.workpiece.{key}', '' if default is None else default,
                        WORKPIECE_DOCS[key], read_only=True)
        if f'scenario.workpiece.{key}' in node._parameter_overrides:
            given[key] = value
    return given


def declare_disturbance(node: Node) -> Disturbance:
    """Declare ``scenario.disturbance.*`` (read-only) and build the disturbance."""
    return make_disturbance(declare_disturbance_spec(node))


def program_cut(spec: dict[str, Any], workpiece: dict[str, Any], machine: MachineParams,
                rate_hz: float, follows_program: bool,
                line_at_step: Callable[[int], int]) -> tuple[float | None, CutRun | None,
                                                             WorkpieceSpec | None]:
    """The program's planned end [s] (None unless ``follows_program``), the workpiece's cut
    (None: nothing is cut) and its stock, from the trajectory spec and the workpiece keys.

    Raises:
        ConfigError: the workpiece section is invalid, or it has no part program.
    """
    end_s = None
    cut = None
    try:
        piece = workpiece_spec(workpiece)
    except ValueError as err:
        raise ConfigError(f'scenario.workpiece.{err}') from err
    if piece is not None and spec['type'] != 'program':
        raise ConfigError('scenario.workpiece needs a part program (scenario.trajectory.'
                          'type: program): the tool and the spindle come from it')
    if follows_program or piece is not None:
        spec.pop('ramp_s', None)
        run = load_program_run(spec, machine, rate_hz, mode=machine.kinematics)
        if follows_program:
            end_s = run.end_s
        if piece is not None:
            try:
                cut = cut_run(piece, run, machine, rate_hz, line_at_step)
            except ValueError as err:
                raise ConfigError(f'scenario.workpiece: {err}') from err
    return end_s, cut, piece

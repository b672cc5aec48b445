"""Scenario and controller configuration read from ROS 2 parameter files."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .control import LAW_NAMES, ControlLaw, make_law
from .disturbance import Disturbance, make_disturbance
from .dynamics import Dynamics
from .gantry_dynamics import GantryDynamics
from .machine_control import CT_ROD_GAINS, MACHINE_DEFAULT_GAINS, MachineLaw, make_machine_law
from .params import ConfigError, MachineParams, read_ros_parameters
from .trajectory import Trajectory, make_trajectory
from .workpiece import WorkpieceSpec, workpiece_spec

__all__ = [
    'DEFAULT_GAINS',
    'GAIN_MAX',
    'ControllerConfig',
    'Scenario',
    'check_gains',
    'load_controller_config',
    'load_scenario',
    'subtree',
]

#: Gains used when a file gives none: (kp, kd) per law, in that law's units.
#: pd, pd_gravity: the paper's Kp = 2000 N/m, Kd = 6000 N s/m. computed_torque: Kp =
#: 8000 1/s^2, Kd = 89.4 1/s, the gain sweep's choice (docs/results.md, section 3c; the
#: paper's Kd = 6000 1/s is unstable at a 1 kHz loop, docs/model.md, "Gains").
DEFAULT_GAINS: dict[str, tuple[float, float]] = {
    'pd': (2000.0, 6000.0),
    'pd_gravity': (2000.0, 6000.0),
    'computed_torque': CT_ROD_GAINS,
}


#: Largest gains [the law's units: N/m and N s/m for pd and pd_gravity, 1/s^2 and 1/s for
#: computed_torque]. Any finite error times these stays far from overflow, so every law's
#: command is finite before its saturation (kp = 1e308 gave inf, then NaN, forces).
GAIN_MAX: dict[str, float] = {'kp': 1e9, 'kd': 1e7}


def check_gains(law: str, kp: Any, kd: Any) -> None:
    """Refuse gains outside [0, GAIN_MAX] per rod (they are finite, 1 or 3 values).

    Raises:
        ValueError: a gain is negative, non-finite or above its bound (the message names it).
    """
    for name, value in (('kp', kp), ('kd', kd)):
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f'{law}.{name} must be finite numbers, got {value!r}')
            if not 0.0 <= v <= GAIN_MAX[name]:
                raise ValueError(f'{law}.{name} must be in [0, {GAIN_MAX[name]:g}], got {value!r}')


def subtree(flat: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Nested mapping of the dotted names under ``prefix`` (``a.b.c`` -> {'b': {'c': ..}})."""
    out: dict[str, Any] = {}
    head = f'{prefix}.'
    for key, value in flat.items():
        if not key.startswith(head):
            continue
        node = out
        parts = key[len(head):].split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


@dataclass(frozen=True)
class Scenario:
    """What a run does: the tip trajectory, the disturbance, and how long [s]."""

    name: str
    duration_s: float
    trajectory: dict[str, Any] = field(default_factory=dict)
    disturbance: dict[str, Any] = field(default_factory=lambda: {'type': 'none'})
    workpiece: dict[str, Any] = field(default_factory=dict)
    """The ``workpiece`` section's keys (empty, or material ``none``: no workpiece)."""

    @property
    def workpiece_spec(self) -> WorkpieceSpec | None:
        """The stock to cut, or None.

        Raises:
            ValueError: a bad section (the key named).
        """
        return workpiece_spec(self.workpiece)

    @property
    def is_program(self) -> bool:
        """Whether the trajectory is a part program (``type: program``)."""
        return self.trajectory.get('type') == 'program'

    def make_trajectory(self, start_m: Any = None) -> Trajectory:
        """The scenario's trajectory (``start_m``: tip at t = 0, for a ramp-in) [m].

        Raises:
            ValueError: a bad trajectory, or a program (it needs the machine to be
                planned: ``engraver_ros.nc.run.load_program_run``).
        """
        if self.is_program:
            raise ValueError('trajectory: a program trajectory is planned for a machine '
                             '(engraver_ros.nc.run.load_program_run), not made here')
        return make_trajectory(self.trajectory, start_m=start_m)

    def make_disturbance(self, seed: int | None = None) -> Disturbance:
        """The scenario's disturbance; ``seed`` overrides the file's seed of a random one."""
        spec = dict(self.disturbance)
        if seed is not None and spec.get('type') == 'uniform_random':
            spec['seed'] = seed
        return make_disturbance(spec)


def load_scenario(*paths: str | Path) -> Scenario:
    """Read the ``scenario.*`` parameters of ROS 2 parameter files (later files win).

    Raises:
        ConfigError: a file cannot be read, or the scenario is incomplete or invalid
            (the message names the parameter and the files).
    """
    if not paths:
        raise ConfigError('load_scenario: no scenario file given')
    flat: dict[str, Any] = {}
    for p in paths:
        flat.update(read_ros_parameters(p))
    path = ', '.join(str(p) for p in paths)
    tree = subtree(flat, 'scenario')
    if not tree:
        raise ConfigError(f'{path}: no scenario.* parameters')
    program = dict(tree.get('trajectory', {})).get('type') == 'program'
    try:
        duration = float(tree.get('duration_s', 0.0 if program else math.nan))
    except (TypeError, ValueError):
        duration = math.nan
    if program and duration == 0.0:
        pass  # the program's planned end
    elif not (math.isfinite(duration) and duration > 0.0):
        raise ConfigError(f'{path}: scenario.duration_s must be a positive number of seconds'
                          + (' (or 0: the program\'s end)' if program else ''))
    unknown = sorted(set(tree) - {'name', 'duration_s', 'trajectory', 'disturbance',
                                  'workpiece'})
    if unknown:
        raise ConfigError(f'{path}: unknown parameter scenario.{unknown[0]}')
    scenario = Scenario(name=str(tree.get('name', Path(paths[-1]).stem)), duration_s=duration,
                        trajectory=dict(tree.get('trajectory', {})),
                        disturbance=dict(tree.get('disturbance', {'type': 'none'})),
                        workpiece=dict(tree.get('workpiece', {})))
    try:  # validate now, so a bad file fails before anything runs (a program is planned
        # by the command that runs it, with its machine)
        if scenario.is_program:
            _check_program_spec(scenario.trajectory)
        else:
            scenario.make_trajectory(start_m=(0.0, 0.0, -1.0))
        scenario.make_disturbance()
    except ValueError as err:
        raise ConfigError(f'{path}: scenario.{err}') from err
    try:
        piece = scenario.workpiece_spec  # checked now, before anything runs
    except ValueError as err:
        raise ConfigError(f'{path}: scenario.workpiece.{err}') from err
    if piece is not None and not scenario.is_program:
        raise ConfigError(f'{path}: scenario.workpiece needs a part program '
                          '(scenario.trajectory.type: program): the tool and the '
                          'spindle come from it')
    return scenario


#: The keys of a ``type: program`` trajectory (engraver_ros.nc.run reads them).
PROGRAM_TRAJECTORY_KEYS = ('type', 'file', 'work_offset_m', 'settle_s')


def _check_program_spec(spec: Mapping[str, Any]) -> None:
    unknown = sorted(set(spec) - set(PROGRAM_TRAJECTORY_KEYS))
    if unknown:
        raise ValueError(f'trajectory.{unknown[0]}: not a key of a program trajectory '
                         f'(keys: {", ".join(PROGRAM_TRAJECTORY_KEYS[1:])})')
    if not isinstance(spec.get('file'), str) or not spec.get('file'):
        raise ValueError('trajectory.file: a program trajectory needs a program file')


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's law, per-law gains, model error and force limit."""

    law: str = 'computed_torque'
    gains: dict[str, tuple[Any, Any]] = field(default_factory=lambda: dict(DEFAULT_GAINS))
    mass_scale: float = 1.0
    """Controller model masses over the plant's (1.2: the model is 20 % heavy)."""
    payload_kg: float | None = None
    """Controller model's tool-tip payload [kg]; None: the machine's."""
    force_limit_n: float | None = None
    """Saturation of the commanded rod forces [N]; None: the machine's rod_force_max_n."""
    gantry_gains: dict[str, tuple[Any, Any]] = field(
        default_factory=lambda: dict(GANTRY_DEFAULT_GAINS))
    """Per law, (kp, kd) of the gantry axes (gantry_x, gantry_y), that law's units
    (``controller.<law>.gantry_kp``, ``gantry_kd``; the 5-DOF machine's laws)."""

    def make_machine_law(self, machine: MachineParams, law: str | None = None) -> MachineLaw:
        """Build ``law`` (default: this config's) in the machine's five joints.

        Gains: the gantry's (:attr:`gantry_gains`) then the rods' (:attr:`gains`); the
        model :class:`GantryDynamics` of the machine scaled as :meth:`make_law`'s (the
        head's bodies; the gantry's masses are the machine's); limits the machine's gantry
        axis forces and this config's rod force limit. Its rods' law with the gantry
        clamped is :meth:`make_law`'s law bit for bit.

        Raises:
            ValueError: unknown law, bad gains or limit.
        """
        name = self.law if law is None else law
        head = self.make_law(machine, name)
        gkp, gkd = self.gantry_gains[name]
        kp = [*_two(gkp, f'{name}.gantry_kp'), *head.kp.tolist()]
        kd = [*_two(gkd, f'{name}.gantry_kd'), *head.kd.tolist()]
        assert head.force_limit_n is not None
        limits = [machine.gantry_x_force_max_n, machine.gantry_y_force_max_n,
                  *(head.force_limit_n,) * 3]
        model = GantryDynamics(machine.scaled(self.mass_scale, self.payload_kg))
        return make_machine_law(name, machine, kp, kd, model=model, force_limits_n=limits)

    def make_law(self, machine: MachineParams, law: str | None = None) -> ControlLaw:
        """Build ``law`` (default: this config's) with its gains and its own model."""
        name = self.law if law is None else law
        if name not in LAW_NAMES:
            raise ValueError(f'law must be one of {", ".join(LAW_NAMES)}, got {name!r}')
        kp, kd = self.gains[name]
        check_gains(name, kp, kd)
        model = Dynamics(machine.scaled(self.mass_scale, self.payload_kg))
        limit = machine.rod_force_max_n if self.force_limit_n is None else self.force_limit_n
        if isinstance(limit, (int, float)) and limit > machine.rod_force_max_n:
            raise ValueError(f'force_limit_n ({limit:g} N) must be <= machine.rod_force_max_n '
                             f'({machine.rod_force_max_n:g} N)')
        return make_law(name, kp, kd, model=model, force_limit_n=limit)


def _two(value: Any, name: str) -> list[float]:
    """Two gains (a scalar is broadcast) as floats."""
    vals = [value, value] if isinstance(value, (int, float)) else list(value)
    if len(vals) != 2:
        raise ValueError(f'{name} needs 2 values (gantry_x, gantry_y), got {len(vals)}')
    return [float(v) for v in vals]


#: Default gantry (kp, kd) per law: :data:`machine_control.MACHINE_DEFAULT_GAINS`' first two.
GANTRY_DEFAULT_GAINS: dict[str, tuple[list[float], list[float]]] = {
    name: (list(kp[:2]), list(kd[:2])) for name, (kp, kd) in MACHINE_DEFAULT_GAINS.items()}


def load_controller_config(*paths: str | Path) -> ControllerConfig:
    """Merge the ``controller.*`` parameters of parameter files (later files win).

    Raises:
        ConfigError: a file cannot be read or holds an unknown or invalid value.
    """
    flat: dict[str, Any] = {}
    for path in paths:
        flat.update(read_ros_parameters(path))
    tree = subtree(flat, 'controller')
    source = ', '.join(str(p) for p in paths) or '<defaults>'
    gains = dict(DEFAULT_GAINS)
    gantry = dict(GANTRY_DEFAULT_GAINS)
    law = tree.pop('law', 'computed_torque')
    model = tree.pop('model', {})
    limit = tree.pop('force_limit_n', None)
    for name in LAW_NAMES:
        section = tree.pop(name, {})
        extra = sorted(set(section) - {'kp', 'kd', 'gantry_kp', 'gantry_kd'})
        if extra:
            raise ConfigError(f'{source}: unknown parameter controller.{name}.{extra[0]}')
        gains[name] = (section.get('kp', gains[name][0]), section.get('kd', gains[name][1]))
        gantry[name] = (section.get('gantry_kp', gantry[name][0]),
                        section.get('gantry_kd', gantry[name][1]))
    if tree:
        raise ConfigError(f'{source}: unknown parameter controller.{sorted(tree)[0]}')
    extra = sorted(set(model) - {'mass_scale', 'payload_kg'})
    if extra:
        raise ConfigError(f'{source}: unknown parameter controller.model.{extra[0]}')
    config = ControllerConfig(law=law, gains=gains,
                              mass_scale=model.get('mass_scale', 1.0),
                              payload_kg=model.get('payload_kg'), force_limit_n=limit,
                              gantry_gains=gantry)
    # validated against the default machine, with room for any force limit (the run
    # checks the limit against its own machine's rod_force_max_n)
    machine = MachineParams()
    if isinstance(limit, (int, float)) and math.isfinite(limit) and limit > 0:
        machine = dataclasses.replace(machine, rod_force_max_n=max(float(limit),
                                                                    machine.rod_force_max_n))
    try:
        for name in LAW_NAMES:
            config.make_law(machine, name)
            config.make_machine_law(machine, name)
        config.make_law(machine)
    except ValueError as err:
        raise ConfigError(f'{source}: controller.{err}') from err
    return config

"""Machine description of the parallel working head: a typed, validated, immutable record."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .tool import TOOL_SHAPES, Tool, make_tool

__all__ = [
    'KINEMATICS_MODES',
    'ConfigError',
    'MachineParams',
    'check_machine_complete',
    'load_machine_params',
    'read_parameter_text',
    'read_ros_parameters',
]

#: Namespace of the machine parameters inside a ROS 2 parameter file.
MACHINE_NAMESPACE = 'machine'
#: Values of ``machine.kinematics``: the gantry clamped at home (the paper) or 5-axis TCP.
KINEMATICS_MODES: tuple[str, ...] = ('head_only', 'tcp')
#: The values each string field of :class:`MachineParams` may take.
_STRING_CHOICES: dict[str, tuple[str, ...]] = {'kinematics': KINEMATICS_MODES,
                                                'tool_shapes': TOOL_SHAPES}


class ConfigError(ValueError):
    """A configuration file or mapping is missing, malformed or out of range."""


def _vec3(value: Any, name: str) -> tuple[float, float, float]:
    try:
        items = tuple(float(v) for v in value)
    except TypeError as err:
        raise ValueError(f'{name} must be a list of 3 numbers, got {value!r}') from err
    if len(items) != 3:
        raise ValueError(f'{name} must have 3 entries, got {len(items)}')
    return items[0], items[1], items[2]


def _floats(value: Any, name: str) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ValueError(f'{name} must be a list of numbers, got {value!r}')
    items = tuple(value)
    if not items or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in items):
        raise ValueError(f'{name} must be a non-empty list of numbers, got {value!r}')
    return tuple(float(v) for v in items)


def _ints(value: Any, name: str) -> tuple[int, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ValueError(f'{name} must be a list of whole numbers, got {value!r}')
    items = tuple(value)
    if not items or any(isinstance(v, bool) or not isinstance(v, int) for v in items):
        raise ValueError(f'{name} must be a non-empty list of whole numbers, got {value!r}')
    return tuple(int(v) for v in items)


def _strings(value: Any, name: str) -> tuple[str, ...]:
    choices = _STRING_CHOICES[name]
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ValueError(f'{name} must be a list of names, got {value!r}')
    items = tuple(value)
    if not items or any(v not in choices for v in items):
        raise ValueError(f'{name} must be a non-empty list of {", ".join(choices)}, got '
                         f'{value!r}')
    return items


#: The tool table's lists, each one entry per tool (as ``tool_numbers``).
_TOOL_LISTS = ('tool_length_offsets_m', 'tool_shapes', 'tool_diameters_m',
               'tool_included_angles_rad', 'tool_flutes', 'tool_flute_lengths_m')


@dataclass(frozen=True)
class MachineParams:
    """Geometry, masses and limits of the 3-DOF parallel working head (SI units).

    Every field name ends with its unit. Values marked *paper* come from the study;
    the others are project choices documented in ``docs/model.md`` and
    ``config/machine.yaml``.
    """

    # Geometry.
    r1_m: float = 0.378
    """Radius of the circle of Hooke joints B1..B3 on the static platform [m] (paper)."""
    r2_m: float = 0.25
    """Radius of the circle of ball joints b1..b3 on the moving platform [m] (paper)."""
    tool_length_m: float = 0.15
    """Ld: moving-platform centre to tool tip along the chain axis [m] (choice)."""

    # Moving platform (with spindle, tool and the chain's slider).
    platform_mass_kg: float = 35.0
    """Moving platform mass [kg] (paper)."""
    platform_com_offset_m: float = 0.05
    """Platform centre of mass below the ball-joint plane, on the axis [m] (choice)."""
    platform_inertia_kg_m2: tuple[float, float, float] = (0.6, 0.6, 1.1)
    """Principal inertia about the platform's centre of mass, platform x, y, z [kg m^2] (choice)."""

    # Telescopic rods (three identical), 25 kg in total each (paper).
    cylinder_mass_kg: float = 15.0
    """Cylinder (on the Hooke joint Bi) mass [kg] (choice, 15 + 10 = paper's 25 kg)."""
    cylinder_com_m: float = 0.12
    """Cylinder centre of mass: distance from Bi along the rod [m] (choice)."""
    cylinder_inertia_kg_m2: float = 0.12
    """Cylinder transverse inertia about its centre of mass [kg m^2] (choice)."""
    piston_mass_kg: float = 10.0
    """Piston (on the ball joint bi) mass [kg] (choice)."""
    piston_com_m: float = 0.12
    """Piston centre of mass: distance from bi back along the rod [m] (choice)."""
    piston_inertia_kg_m2: float = 0.08
    """Piston transverse inertia about its centre of mass [kg m^2] (choice)."""

    # Central constraint chain: the prismatic guide that turns on the Hooke joint A1.
    chain_mass_kg: float = 0.0
    """Guide mass [kg] (choice; 0 leaves it out, the paper gives none)."""
    chain_com_m: float = 0.15
    """Guide centre of mass below A1 on the axis [m] (choice)."""
    chain_inertia_kg_m2: tuple[float, float, float] = (0.05, 0.05, 0.005)
    """Guide principal inertia about its centre of mass, x, y, z [kg m^2] (choice)."""

    payload_mass_kg: float = 0.0
    """Point mass at the tool tip [kg] (choice; for model-error studies)."""
    gravity_m_s2: float = 9.80665
    """Gravitational acceleration, along -Z of base_link [m/s^2] (standard)."""

    # Limits.
    rod_length_min_m: float = 0.25
    """Shortest rod length, Bi to bi [m] (choice)."""
    rod_length_max_m: float = 0.60
    """Longest rod length, Bi to bi [m] (choice)."""
    zp_min_m: float = 0.20
    """Shortest extension Zp of the constraint chain [m] (choice)."""
    zp_max_m: float = 0.55
    """Longest extension Zp of the constraint chain [m] (choice)."""
    tilt_max_rad: float = 0.5236
    """Largest |alpha| and |beta| the Hooke joint A1 allows [rad] (choice, 30 deg)."""
    rod_force_max_n: float = 10000.0
    """Largest axial force an actuator delivers, either sign [N] (choice)."""
    external_force_max_n: float = 5000.0
    """Largest magnitude of a push from outside (disturbance/wrench) the plant takes [N]
    (choice: half the rod force limit; a larger one is dropped and counted)."""
    end_stop_stiffness_n_m: float = 2.0e6
    """Stiffness of each rod's end stop beyond its stroke [N/m] (choice)."""
    end_stop_damping_n_s_m: float = 2.0e4
    """Damping of each rod's end stop beyond its stroke [N s/m] (choice)."""
    home_zp_m: float = 0.35
    """Extension of the home pose (alpha = beta = 0) [m] (choice)."""

    # NC limits: what the part-program planner may ask of the machine.
    path_velocity_max_m_s: float = 0.25
    """Largest tip speed: the rapid (G0) speed and the cap on any feed [m/s] (choice)."""
    path_acceleration_max_m_s2: float = 2.0
    """Largest tip acceleration, tangential and normal together [m/s^2] (choice)."""
    path_jerk_max_m_s3: float = 50.0
    """Largest rate of the tip's tangential acceleration (the S-curve's jerk) [m/s^3] (choice)."""
    path_tolerance_m: float = 5.0e-5
    """G64 without P: largest deviation of a corner blend from the programmed path [m] (choice)."""
    rod_velocity_max_m_s: float = 0.2
    """Largest rod rate the planner may command, each rod [m/s] (choice)."""
    rod_acceleration_max_m_s2: float = 2.0
    """Largest rod acceleration the planner may command, each rod [m/s^2] (choice)."""
    tool_length_offsets_m: tuple[float, ...] = (0.0, 0.01, 0.025)
    """Tool table: each tool's length offset; G43 H n moves the controlled point by tool n's
    along +Z [m] (choice)."""
    # The rest of the tool table, one entry per tool as in the offsets (LinuxCNC's tool
    # table, docs/workpiece.md "Tools"): the same length for every list.
    tool_numbers: tuple[int, ...] = (1, 2, 3)
    """Tool table: each tool's number, as T n and G43 H n name it (unique, >= 1) [-] (choice)."""
    tool_shapes: tuple[str, ...] = ('v_bit', 'v_bit', 'ball_end')
    """Tool table: each tool's shape, v_bit, ball_end or flat_end [-] (choice)."""
    tool_diameters_m: tuple[float, ...] = (0.0002, 0.0001, 0.001)
    """Tool table: v_bit: the flat tip's diameter (0: sharp); ball_end: the ball's diameter;
    flat_end: the cutter's diameter [m] (choice)."""
    tool_included_angles_rad: tuple[float, ...] = (math.pi / 2.0, math.pi / 3.0, 0.0)
    """Tool table: a v_bit's included angle (0 for the other shapes) [rad] (choice: 90 and
    60 degrees)."""
    tool_flutes: tuple[int, ...] = (2, 1, 2)
    """Tool table: each tool's flute count [-] (choice)."""
    tool_flute_lengths_m: tuple[float, ...] = (0.006, 0.006, 0.008)
    """Tool table: each tool's fluted length above its tip; deeper in the material is the
    shank [m] (choice)."""

    # The gantry (the 5-DOF machine, docs/model.md "The gantry"): X carriage on a ball
    # screw, carried by the Y bridge on a rack; both carry the head. Values of a plausible
    # small engraving gantry (the paper gives none).
    kinematics: str = 'head_only'
    """Kinematic mode, one of head_only (the paper: the gantry clamped at home, the head's
    tilts move the tip) or tcp (5-axis tool-centre-point: the head takes Z and the tilts,
    the gantry X and Y) [-] (choice)."""
    static_platform_mass_kg: float = 150.0
    """The head's static platform (the Hooke joints' plate), which the X carriage carries
    [kg] (paper: 150 kg; the head alone never moves it)."""
    gantry_x_mass_kg: float = 40.0
    """Moving mass of the X carriage itself (plate, nut, bearings), the head's static
    platform and moving bodies not [kg] (choice)."""
    gantry_y_mass_kg: float = 90.0
    """Moving mass of the Y bridge (X rail, screw and motor), the carriage not [kg] (choice)."""
    gantry_x_lead_m: float = 0.01
    """X ball-screw lead: travel per screw turn [m] (choice, 10 mm)."""
    gantry_x_motor_inertia_kg_m2: float = 5.0e-5
    """X motor rotor plus screw inertia about the screw axis [kg m^2] (choice: a small servo
    2e-5 and a 16 mm screw 3e-5; 19.7 kg reflected through the lead, J (2 pi / lead)^2)."""
    gantry_y_pinion_radius_m: float = 0.025
    """Y rack pinion pitch radius [m] (choice)."""
    gantry_y_motor_inertia_kg_m2: float = 1.0e-2
    """Y motor rotor plus pinion inertia, reflected to the pinion shaft [kg m^2] (choice: a
    1e-4 rotor through a 10:1 gearbox; 16 kg reflected through the radius, J / r^2)."""
    gantry_x_viscous_n_s_m: float = 60.0
    """X viscous friction [N s/m] (choice)."""
    gantry_y_viscous_n_s_m: float = 100.0
    """Y viscous friction [N s/m] (choice)."""
    gantry_x_coulomb_n: float = 15.0
    """X Coulomb friction [N] (choice)."""
    gantry_y_coulomb_n: float = 30.0
    """Y Coulomb friction [N] (choice)."""
    gantry_coulomb_velocity_m_s: float = 1.0e-3
    """Speed over which the Coulomb friction rises smoothly (tanh(v / this)) [m/s] (choice:
    smooth enough for RK4 at 1 kHz)."""
    gantry_x_force_max_n: float = 3000.0
    """X axis force limit, either sign [N] (choice)."""
    gantry_y_force_max_n: float = 4000.0
    """Y axis force limit, either sign [N] (choice)."""
    gantry_x_velocity_max_m_s: float = 0.5
    """X axis speed limit [m/s] (choice)."""
    gantry_y_velocity_max_m_s: float = 0.5
    """Y axis speed limit [m/s] (choice)."""
    gantry_x_acceleration_max_m_s2: float = 3.0
    """X axis acceleration limit the planner may command [m/s^2] (choice)."""
    gantry_y_acceleration_max_m_s2: float = 3.0
    """Y axis acceleration limit the planner may command [m/s^2] (choice)."""
    gantry_x_min_m: float = -0.25
    """X travel, lower end (home 0 at its middle) [m] (choice: 500 mm of travel)."""
    gantry_x_max_m: float = 0.25
    """X travel, upper end [m] (choice)."""
    gantry_y_min_m: float = -0.2
    """Y travel, lower end [m] (choice: 400 mm of travel)."""
    gantry_y_max_m: float = 0.2
    """Y travel, upper end [m] (choice)."""

    # Not fields (no annotation): the names whose values are 3-vectors, and lists.
    _vectors = ('platform_inertia_kg_m2', 'chain_inertia_kg_m2')
    _lists = ('tool_length_offsets_m', 'tool_diameters_m', 'tool_included_angles_rad',
              'tool_flute_lengths_m')
    _int_lists = ('tool_numbers', 'tool_flutes')
    _string_lists = ('tool_shapes',)
    _strings = ('kinematics',)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in self._vectors:
                vec = _vec3(value, f.name)
                object.__setattr__(self, f.name, vec)
                values: tuple[Any, ...] = vec
            elif f.name in self._lists:
                values = _floats(value, f.name)
                object.__setattr__(self, f.name, values)
            elif f.name in self._int_lists:
                object.__setattr__(self, f.name, _ints(value, f.name))
                continue
            elif f.name in self._string_lists:
                object.__setattr__(self, f.name, _strings(value, f.name))
                continue
            elif f.name in self._strings:
                if value not in _STRING_CHOICES[f.name]:
                    raise ValueError(f'{f.name} must be one of {_STRING_CHOICES[f.name]}, got '
                                     f'{value!r}')
                continue
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f'{f.name} must be a number, got {value!r}')
                object.__setattr__(self, f.name, float(value))
                values = (float(value),)
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
        self._validate()

    def _validate(self) -> None:
        positive = ('r1_m', 'r2_m', 'platform_mass_kg', 'rod_length_min_m', 'zp_min_m',
                    'tilt_max_rad', 'rod_force_max_n', 'external_force_max_n',
                    'path_velocity_max_m_s', 'path_acceleration_max_m_s2',
                    'path_jerk_max_m_s3', 'rod_velocity_max_m_s', 'rod_acceleration_max_m_s2',
                    'gantry_x_mass_kg', 'gantry_y_mass_kg', 'gantry_x_lead_m',
                    'gantry_y_pinion_radius_m', 'gantry_coulomb_velocity_m_s',
                    'gantry_x_force_max_n', 'gantry_y_force_max_n', 'gantry_x_velocity_max_m_s',
                    'gantry_y_velocity_max_m_s', 'gantry_x_acceleration_max_m_s2',
                    'gantry_y_acceleration_max_m_s2')
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)}')
        non_negative = ('static_platform_mass_kg', 'tool_length_m', 'platform_com_offset_m',
                        'cylinder_mass_kg',
                        'cylinder_com_m', 'cylinder_inertia_kg_m2', 'piston_mass_kg',
                        'piston_com_m', 'piston_inertia_kg_m2', 'chain_mass_kg', 'chain_com_m',
                        'payload_mass_kg', 'gravity_m_s2', 'end_stop_stiffness_n_m',
                        'end_stop_damping_n_s_m', 'path_tolerance_m',
                        'gantry_x_motor_inertia_kg_m2', 'gantry_y_motor_inertia_kg_m2',
                        'gantry_x_viscous_n_s_m', 'gantry_y_viscous_n_s_m',
                        'gantry_x_coulomb_n', 'gantry_y_coulomb_n')
        for name in non_negative:
            if getattr(self, name) < 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        for name in self._vectors:
            ix, iy, iz = getattr(self, name)
            if min(ix, iy, iz) < 0.0:
                raise ValueError(f'{name} must be >= 0, got {(ix, iy, iz)}')
            if ix + iy < iz or iy + iz < ix or iz + ix < iy:
                raise ValueError(f'{name} violates the triangle inequality of principal '
                                 f'inertia, got {(ix, iy, iz)}')
        for axis in ('x', 'y'):
            lo, hi = getattr(self, f'gantry_{axis}_min_m'), getattr(self, f'gantry_{axis}_max_m')
            if not lo <= 0.0 <= hi or lo >= hi:
                raise ValueError(f'gantry_{axis}_min_m ({lo}) < gantry_{axis}_max_m ({hi}) must '
                                 'hold, with the home 0 between them')
        self._validate_tools()
        if self.r2_m >= self.r1_m:
            raise ValueError(f'r2_m ({self.r2_m}) must be smaller than r1_m ({self.r1_m})')
        if self.rod_length_min_m >= self.rod_length_max_m:
            raise ValueError(f'rod_length_min_m ({self.rod_length_min_m}) must be smaller than '
                             f'rod_length_max_m ({self.rod_length_max_m})')
        if self.zp_min_m >= self.zp_max_m:
            raise ValueError(f'zp_min_m ({self.zp_min_m}) must be smaller than zp_max_m '
                             f'({self.zp_max_m})')
        if self.tilt_max_rad >= math.pi / 2:
            raise ValueError(f'tilt_max_rad must be < pi/2, got {self.tilt_max_rad}')
        if not self.zp_min_m <= self.home_zp_m <= self.zp_max_m:
            raise ValueError(f'home_zp_m ({self.home_zp_m}) must lie in [zp_min_m, zp_max_m] '
                             f'= [{self.zp_min_m}, {self.zp_max_m}]')
        home_rod = math.hypot(self.r1_m - self.r2_m, self.home_zp_m)
        if not self.rod_length_min_m <= home_rod <= self.rod_length_max_m:
            raise ValueError(f'home_zp_m ({self.home_zp_m}) gives rod length {home_rod:.4f} m '
                             f'outside [rod_length_min_m, rod_length_max_m]')

    def _validate_tools(self) -> None:
        """One entry per tool in every list of the tool table, unique numbers, and a tool
        that each entry's shape accepts."""
        n = len(self.tool_numbers)
        for name in _TOOL_LISTS:
            if len(getattr(self, name)) != n:
                raise ValueError(f'{name} has {len(getattr(self, name))} entries, tool_numbers '
                                 f'{n}: the tool table needs one entry per tool in each list')
        if len(set(self.tool_numbers)) != n or min(self.tool_numbers) < 1:
            raise ValueError(f'tool_numbers must be unique and >= 1, got {self.tool_numbers}')
        self.tool_table  # noqa: B018 - builds every tool: a dimension its shape refuses

    @property
    def tool_table(self) -> dict[int, Tool]:
        """The tools by number.

        Raises:
            ValueError: an entry its shape refuses, naming the tool and the list.
        """
        table = {}
        for i, number in enumerate(self.tool_numbers):
            try:
                table[number] = make_tool(
                    self.tool_shapes[i], self.tool_diameters_m[i],
                    self.tool_included_angles_rad[i], self.tool_flutes[i],
                    self.tool_flute_lengths_m[i])
            except ValueError as err:
                raise ValueError(f'tool {number} (entry {i + 1} of the tool table): '
                                 f'{err}') from err
        return table

    @property
    def tool_offsets_by_number(self) -> dict[int, float]:
        """Each tool's length offset by its number [m]."""
        return dict(zip(self.tool_numbers, self.tool_length_offsets_m, strict=True))

    @property
    def rod_mass_kg(self) -> float:
        """Total mass of one telescopic rod [kg]."""
        return self.cylinder_mass_kg + self.piston_mass_kg

    def scaled(self, mass_scale: float = 1.0, payload_kg: float | None = None) -> MachineParams:
        """Return a copy with every mass and inertia scaled (a model-error study's model).

        Args:
            mass_scale: factor on every mass and inertia (1.2 is a 20 % overestimate).
            payload_kg: tool-tip point mass of the copy [kg], not scaled; None scales
                this one's.

        Raises:
            ValueError: mass_scale is not a positive finite number.
        """
        if not (math.isfinite(mass_scale) and mass_scale > 0.0):
            raise ValueError(f'mass_scale must be a positive finite number, got {mass_scale}')
        s = mass_scale
        return dataclasses.replace(
            self,
            platform_mass_kg=self.platform_mass_kg * s,
            platform_inertia_kg_m2=_vec3([v * s for v in self.platform_inertia_kg_m2], 'x'),
            cylinder_mass_kg=self.cylinder_mass_kg * s,
            cylinder_inertia_kg_m2=self.cylinder_inertia_kg_m2 * s,
            piston_mass_kg=self.piston_mass_kg * s,
            piston_inertia_kg_m2=self.piston_inertia_kg_m2 * s,
            chain_mass_kg=self.chain_mass_kg * s,
            chain_inertia_kg_m2=_vec3([v * s for v in self.chain_inertia_kg_m2], 'x'),
            payload_mass_kg=self.payload_mass_kg * s if payload_kg is None else payload_kg,
        )

    def as_parameters(self) -> dict[str, Any]:
        """Return the fields as ROS 2 parameter values (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every parameter, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def field_doc(cls, name: str) -> str:
        """One-line description (with unit and source) of field ``name``."""
        return _field_docs().get(name, name)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str = '<mapping>',
                     complete: bool = False) -> MachineParams:
        """Build from a flat mapping of field names; unknown names are an error.

        Args:
            values: field name -> value.
            source: where the values came from (a file), for the messages.
            complete: every field must be given (a machine file, the nodes' parameters);
                False lets missing fields keep their defaults (tests, studies).

        Raises:
            ConfigError: a name is unknown, missing (``complete``) or a value is invalid;
                the message names the parameter and ``source``.
        """
        known = set(cls.field_names())
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown machine parameter {MACHINE_NAMESPACE}.'
                              f'{unknown[0]} (known: {", ".join(sorted(known))})')
        if complete:
            check_machine_complete(values, source)
        try:
            return cls(**dict(values))
        except (TypeError, ValueError) as err:
            raise ConfigError(f'{source}: {MACHINE_NAMESPACE}.{err}') from err


@functools.cache
def _field_docs() -> dict[str, str]:
    """Field docstrings, read from this module's source (they are attribute docstrings),
    once per process and only in one that asks (the nodes declaring their parameters).
    The file is parsed whole: inspect.getsource would parse it and tokenize the class
    again, three times the cost."""
    import ast

    tree = ast.parse(Path(__file__).read_text(encoding='utf-8'))
    body = next(node.body for node in tree.body
                if isinstance(node, ast.ClassDef) and node.name == MachineParams.__name__)
    docs: dict[str, str] = {}
    for node, nxt in itertools.pairwise(body):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)):
            docs[node.target.id] = str(nxt.value.value)
    return docs


class RosYamlLoader(yaml.SafeLoader):  # type: ignore[misc]
    """PyYAML's safe loader reading numbers as rcl does: ``1e3`` and ``1.0e12`` are doubles.

    PyYAML (YAML 1.1) wants a dot and a signed exponent for a float and reads ``1.0e12``
    as a string; rcl's parser reads it as a double, so the nodes would get a number where
    the `engraver` command saw text.
    """


RosYamlLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def read_parameter_text(path: Path) -> str:
    """The text of a parameter file.

    Raises:
        ConfigError: the file cannot be read (the message names it and why).
    """
    try:
        return path.read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(f'{path}: cannot read parameter file ({err.strerror})') from err


def read_ros_parameters(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 parameter file into one flat ``{dotted.name: value}`` mapping.

    Sections are merged in file order: ``/**`` first applies to every node; a section
    keyed by ``node_name`` (with or without a leading slash) applies to that node.

    Args:
        path: the YAML file.
        node_name: the node whose sections to merge besides ``/**``; None merges all.

    Raises:
        ConfigError: the file is missing, is not YAML, or has no ``ros__parameters``.
    """
    path = Path(path)
    text = read_parameter_text(path)
    try:
        doc = yaml.load(text, Loader=RosYamlLoader)
    except yaml.YAMLError as err:
        raise ConfigError(f'{path}: not valid YAML ({err})') from err
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{path}: expected a mapping of node names to ros__parameters')
    merged: dict[str, Any] = {}
    found = False
    for key, section in doc.items():
        name = str(key).lstrip('/')
        applies = key == '/**' or node_name is None or name == node_name.lstrip('/')
        if not applies:
            continue
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ConfigError(f'{path}: section {key!r} has no ros__parameters mapping')
        params = section['ros__parameters']
        if not isinstance(params, Mapping):
            raise ConfigError(f'{path}: {key!r}.ros__parameters must be a mapping')
        merged.update(_flatten(params))
        found = True
    if not found:
        raise ConfigError(f'{path}: no ros__parameters section for /** or {node_name!r}')
    return merged


def check_machine_complete(values: Mapping[str, Any], source: str) -> None:
    """Refuse a machine that lacks a field: every ``machine.*`` value must come from a file.

    Args:
        values: field name (without ``machine.``) -> value.
        source: the files or parameters the values came from, for the message.

    Raises:
        ConfigError: a field is missing (the message names the first and counts the rest).
    """
    missing = [n for n in MachineParams.field_names() if n not in values]
    if missing:
        more = f' and {len(missing) - 1} more' if len(missing) > 1 else ''
        # a partial file: the user meant to change a few values of the whole machine
        hint = ('; a file with only the values you change goes after the whole machine, '
                'which it then overrides: --params-file config/machine.yaml '
                '--params-file yours.yaml' if values else '')
        raise ConfigError(f'{source}: missing machine parameter {MACHINE_NAMESPACE}.'
                          f'{missing[0]}{more} (every machine.* value must come from a '
                          f'parameter file, e.g. config/machine.yaml{hint})')


def load_machine_params(path: str | Path, node_name: str | None = None) -> MachineParams:
    """Load the ``machine.*`` parameters of a ROS 2 parameter file.

    The file is the machine: every field must be in it (no default is used).

    Raises:
        ConfigError: the file cannot be read, or a machine parameter is unknown, missing
            or invalid (the message names the parameter and the file).
    """
    flat = read_ros_parameters(path, node_name)
    prefix = f'{MACHINE_NAMESPACE}.'
    values = {k[len(prefix):]: v for k, v in flat.items() if k.startswith(prefix)}
    return MachineParams.from_mapping(values, source=str(path), complete=True)

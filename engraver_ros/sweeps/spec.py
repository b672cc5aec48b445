"""A sweep's spec file, read strictly: every key known, every error with its file and line.

The file (YAML; docs/sweeps.md has a full example)::

    name: ct_gains                   # optional: the sweep's name (default: the file's stem)
    base:                            # the run every point starts from, as bringup takes it
      scenario: experiment_1kN.yaml  # --scenario (a config name or a path)
      program: engrave_text.ngc      # --program (optional: a part program instead of the
                                     # scenario's trajectory; a path or a config name)
      law: computed_torque           # --law (optional)
      machine: machine.yaml          # --machine (optional)
      params_files: [computed_torque.yaml]  # --params-file, in order (optional)
      rate_hz: 1000.0                # [Hz] (optional, default 1000)
    seed: 20261223                   # the sweep's SeedSequence entropy (optional: drawn once
                                     # and recorded in the sweep's folder)
    grid:                            # every combination of these values
      scenario.disturbance.magnitude_n: [0.0, 1000.0, 2000.0]
      controller.computed_torque.kp: {geomspace: [500.0, 8000.0, 5]}
    zip:                             # lists of one length that vary together (one axis)
      controller.computed_torque.kp: [[1e3, 1e3, 1e3], [4e3, 4e3, 4e3]]
      controller.computed_torque.kd: [[63.2, 63.2, 63.2], [126.5, 126.5, 126.5]]
    random:                          # N samples of named distributions (one axis)
      samples: 8
      scenario.disturbance.start_s: {uniform: [1.5, 2.5]}
    seeds: 20                        # repeats of every point, each with its own seed
    metrics: [settled_tip_error_max_m, recovery_time_s]
    settle_s: 3.0                    # [s] start of the settled window (optional)

A parameter is any key the strict parameter files accept for a run of the one-process
loop (``machine.*``, ``controller.*``, ``scenario.*`` and the trajectory generator's
``feed_override``, which the loop takes at the start as the node does); each point's
values are checked
as its parameter file before any point runs (:func:`~.points.check_points`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.params import RosYamlLoader
from .metrics import METRICS

__all__ = ['DISTRIBUTIONS', 'RANGES', 'SweepError', 'SweepSpec', 'load_spec']

#: The keys of a spec's top level.
TOP_KEYS = ('name', 'base', 'seed', 'grid', 'zip', 'random', 'seeds', 'metrics', 'settle_s')
#: The keys of ``base``.
BASE_KEYS = ('scenario', 'program', 'law', 'machine', 'params_files', 'rate_hz')
#: A range written as a mapping: its numpy function, and its arguments (start, stop, num).
RANGES: dict[str, Callable[[float, float, int], Any]] = {'linspace': np.linspace,
                                                        'geomspace': np.geomspace}
#: ``random:``'s distributions and their two arguments (numpy.random.Generator's methods).
DISTRIBUTIONS = {'uniform': 'low, high', 'loguniform': 'low, high', 'normal': 'mean, std',
                 'integers': 'low, high (high excluded)'}


class SweepError(ValueError):
    """A spec that cannot run: the message starts with its file and line."""


@dataclass(frozen=True)
class Axis:
    """One axis of the sweep: the parameters it sets and their values at each of its steps."""

    kind: str
    """grid, zip or random."""
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    """One tuple of values (one per key) for each step of the axis."""


@dataclass(frozen=True)
class SweepSpec:
    """A sweep, as its spec file gives it (see the module's docstring)."""

    path: Path
    name: str
    scenario: str | None
    law: str | None
    machine: str | None
    params_files: tuple[str, ...]
    rate_hz: float
    """[Hz]"""
    program: str | None
    """The part program (a path or a config name; None: the scenario's trajectory)."""
    axes: tuple[Axis, ...]
    random: dict[str, tuple[str, float, float]]
    """Parameter -> (distribution, its two arguments), sampled per point of ``random``."""
    samples: int
    """Samples of ``random`` (0: none)."""
    seeds: int
    """Repeats of every point with its own seed (0: no seed given to the runs)."""
    seed: int | None
    """The sweep's SeedSequence entropy (None: drawn at the first start)."""
    metrics: tuple[str, ...]
    settle_s: float | None
    """[s] (None: the analysis' default)."""
    lines: dict[str, int] = field(default_factory=dict, compare=False)
    """Each varied parameter and each top-level key -> the line of its key (1-based)."""
    digest: str = ''
    """sha256 of the spec file's bytes (in every result row)."""

    @property
    def parameters(self) -> tuple[str, ...]:
        """Every varied parameter, in spec order."""
        return tuple(k for a in self.axes for k in a.keys) + tuple(self.random)

    def where(self, key: str | None = None) -> str:
        """``<file>:<line>`` of a varied parameter (or the file)."""
        line = self.lines.get(key or '')
        return f'{self.path}:{line}' if line else str(self.path)


def _at(path: Path, node: yaml.Node) -> str:
    return f'{path}:{node.start_mark.line + 1}'


def _value(node: yaml.Node) -> Any:
    return yaml.load(yaml.serialize(node), Loader=RosYamlLoader)


def _mapping(path: Path, node: yaml.Node, what: str) -> list[tuple[str, yaml.Node, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise SweepError(f'{_at(path, node)}: {what} must be a mapping')
    out = []
    seen: set[str] = set()
    for k, v in node.value:
        key = _value(k)
        if not isinstance(key, str):
            raise SweepError(f'{_at(path, k)}: {what}: key {key!r} is not a string')
        if key in seen:
            raise SweepError(f'{_at(path, k)}: {what}: {key} given twice')
        seen.add(key)
        out.append((key, k, v))
    return out


def _number(path: Path, node: yaml.Node, what: str) -> float:
    value = _value(node)
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not np.isfinite(value):
        raise SweepError(f'{_at(path, node)}: {what} must be a finite number, got {value!r}')
    return float(value)


def _count(path: Path, node: yaml.Node, what: str, low: int) -> int:
    value = _value(node)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SweepError(f'{_at(path, node)}: {what} must be a whole number >= {low}, '
                         f'got {value!r}')
    return int(value)


def _values(path: Path, key: str, node: yaml.Node) -> list[Any]:
    """A parameter's list of values, or a range (``{linspace: [a, b, n]}``)."""
    if isinstance(node, yaml.MappingNode):
        entries = _mapping(path, node, key)
        if len(entries) != 1 or entries[0][0] not in RANGES:
            raise SweepError(f'{_at(path, node)}: {key}: a range is one of '
                             f'{", ".join(f"{{{r}: [start, stop, num]}}" for r in RANGES)}')
        name, _, args = entries[0]
        if not isinstance(args, yaml.SequenceNode) or len(args.value) != 3:
            raise SweepError(f'{_at(path, args)}: {key}: {name} takes [start, stop, num]')
        start, stop = (_number(path, n, f'{key}: {name}') for n in args.value[:2])
        num = _count(path, args.value[2], f'{key}: {name} num', 1)
        if name == 'geomspace' and (start <= 0 or stop <= 0):
            raise SweepError(f'{_at(path, args)}: {key}: geomspace needs start and stop > 0')
        return [float(v) for v in RANGES[name](start, stop, num)]
    if not isinstance(node, yaml.SequenceNode) or not node.value:
        raise SweepError(f'{_at(path, node)}: {key}: expected a list of values or a range')
    values = _value(node)
    if any(v is None for v in values):
        raise SweepError(f'{_at(path, node)}: {key}: a value may not be null')
    return _one_type(values)


def _one_type(values: list[Any]) -> list[Any]:
    """Whole numbers among decimals made decimals, at every depth (as a ROS double
    parameter needs: 0 and 1000.0 in one list are both doubles)."""
    flat = [v for x in values for v in (x if isinstance(x, list) else [x])]
    if any(isinstance(v, float) for v in flat) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in flat):
        return [[float(v) for v in x] if isinstance(x, list) else float(x) for x in values]
    return values


def _axes(path: Path, root: dict[str, tuple[yaml.Node, yaml.Node]],
          lines: dict[str, int]) -> list[Axis]:
    axes: list[Axis] = []
    if 'grid' in root:
        for key, k, v in _mapping(path, root['grid'][1], 'grid'):
            lines[key] = k.start_mark.line + 1
            axes.append(Axis('grid', (key,), tuple((x,) for x in _values(path, key, v))))
    if 'zip' in root:
        entries = _mapping(path, root['zip'][1], 'zip')
        columns = []
        for key, k, v in entries:
            if key in lines and '.' in key:
                raise SweepError(f'{_at(path, k)}: zip: {key} is also in grid')
            lines[key] = k.start_mark.line + 1
            columns.append(_values(path, key, v))
        if len({len(c) for c in columns}) > 1:
            raise SweepError(f'{_at(path, root["zip"][0])}: zip: the lists have lengths '
                             f'{[len(c) for c in columns]}, not one length')
        if entries:
            steps = tuple(zip(*columns, strict=True))
            axes.append(Axis('zip', tuple(e[0] for e in entries), steps))
    return axes


def _random(path: Path, node: yaml.Node, lines: dict[str, int]
            ) -> tuple[dict[str, tuple[str, float, float]], int]:
    out: dict[str, tuple[str, float, float]] = {}
    samples = None
    for key, k, v in _mapping(path, node, 'random'):
        if key == 'samples':
            samples = _count(path, v, 'random: samples', 1)
            continue
        if key in lines and '.' in key:
            raise SweepError(f'{_at(path, k)}: random: {key} is also in grid or zip')
        lines[key] = k.start_mark.line + 1
        entries = _mapping(path, v, f'random: {key}')
        if len(entries) != 1 or entries[0][0] not in DISTRIBUTIONS:
            raise SweepError(f'{_at(path, v)}: random: {key}: a distribution is one of '
                             + ', '.join(f'{{{d}: [{a}]}}' for d, a in DISTRIBUTIONS.items()))
        name, _, args = entries[0]
        if not isinstance(args, yaml.SequenceNode) or len(args.value) != 2:
            raise SweepError(f'{_at(path, args)}: random: {key}: {name} takes '
                             f'[{DISTRIBUTIONS[name]}]')
        a, b = (_number(path, n, f'random: {key}: {name}') for n in args.value)
        if (name in ('uniform', 'integers') and not a < b) \
                or (name == 'loguniform' and not 0 < a < b) or (name == 'normal' and b < 0):
            raise SweepError(f'{_at(path, args)}: random: {key}: {name} [{a:g}, {b:g}] is '
                             'empty or not defined')
        out[key] = (name, a, b)
    if out and samples is None:
        raise SweepError(f'{_at(path, node)}: random: samples (how many) is missing')
    if samples is not None and not out:
        raise SweepError(f'{_at(path, node)}: random: samples without a distribution')
    return out, samples or 0


def _base(path: Path, node: yaml.Node) -> dict[str, Any]:
    base: dict[str, Any] = {'params_files': (), 'rate_hz': 1000.0}
    for key, k, v in _mapping(path, node, 'base'):
        if key not in BASE_KEYS:
            raise SweepError(f'{_at(path, k)}: base: unknown key {key!r} (known: '
                             f'{", ".join(BASE_KEYS)})')
        if key == 'rate_hz':
            base[key] = _number(path, v, 'base: rate_hz')
            if base[key] <= 0:
                raise SweepError(f'{_at(path, v)}: base: rate_hz must be > 0')
        elif key == 'params_files':
            files = _value(v)
            if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
                raise SweepError(f'{_at(path, v)}: base: params_files must be a list of '
                                 'file names')
            base[key] = tuple(files)
        else:
            value = _value(v)
            if not isinstance(value, str) or not value:
                raise SweepError(f'{_at(path, v)}: base: {key} must be a file, program or law name')
            base[key] = value
    return base


def _metrics(path: Path, node: yaml.Node) -> tuple[str, ...]:
    names = _value(node)
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise SweepError(f'{_at(path, node)}: metrics must be a list of metric names')
    for name, item in zip(names, node.value, strict=True):
        if name not in METRICS:
            raise SweepError(f'{_at(path, item)}: metrics: unknown metric {name!r} (known: '
                             f'{", ".join(METRICS)})')
    if len(set(names)) != len(names):
        raise SweepError(f'{_at(path, node)}: metrics: a metric is named twice')
    return tuple(names)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep's spec file.

    Raises:
        SweepError: the file is missing or not YAML, a key is unknown, a value is of the
            wrong kind (the message starts with ``<file>:<line>`` and names the key).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise SweepError(f'{path}: cannot read the sweep spec ({err.strerror})') from err
    try:
        node = yaml.compose(data.decode('utf-8'), Loader=RosYamlLoader)
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        mark = getattr(err, 'problem_mark', None)
        line = f':{mark.line + 1}' if mark is not None else ''
        raise SweepError(f'{path}{line}: not valid YAML ({err})') from err
    if node is None:
        raise SweepError(f'{path}: the sweep spec is empty')
    root = {key: (k, v) for key, k, v in _mapping(path, node, 'the spec')}
    for key, (k, _) in root.items():
        if key not in TOP_KEYS:
            raise SweepError(f'{_at(path, k)}: unknown key {key!r} (known: '
                             f'{", ".join(TOP_KEYS)})')
    for key in ('base', 'metrics'):
        if key not in root:
            raise SweepError(f'{path}: {key} is missing')
    lines: dict[str, int] = {key: k.start_mark.line + 1 for key, (k, _) in root.items()}
    axes = _axes(path, root, lines)
    random, samples = _random(path, root['random'][1], lines) if 'random' in root else ({}, 0)
    if not axes and not random and 'seeds' not in root:
        raise SweepError(f'{path}: nothing varies: give grid, zip, random or seeds')
    base = _base(path, root['base'][1])
    name = _value(root['name'][1]) if 'name' in root else path.stem
    if not isinstance(name, str) or not name or '/' in name:
        raise SweepError(f'{_at(path, root["name"][1])}: name must be a word (no /)')
    seed = _count(path, root['seed'][1], 'seed', 0) if 'seed' in root else None
    settle = None
    if 'settle_s' in root:
        settle = _number(path, root['settle_s'][1], 'settle_s')
        if settle < 0:
            raise SweepError(f'{_at(path, root["settle_s"][1])}: settle_s must be >= 0')
    return SweepSpec(path=path, name=name, scenario=base.get('scenario'),
                     law=base.get('law'), machine=base.get('machine'),
                     params_files=base['params_files'], rate_hz=base['rate_hz'],
                     program=base.get('program'), axes=tuple(axes), random=random, samples=samples,
                     seeds=_count(path, root['seeds'][1], 'seeds', 1) if 'seeds' in root else 0,
                     seed=seed, metrics=_metrics(path, root['metrics'][1]),
                     settle_s=settle, lines=lines, digest=hashlib.sha256(data).hexdigest())


def describe(spec: SweepSpec) -> Mapping[str, Any]:
    """What the spec varies, for the sweep's record (JSON-ready): ``parameters`` (grid and
    zip: the report's combinations) and ``sampled`` (random: Monte Carlo draws, which the
    report takes together with the seeds)."""
    return {'name': spec.name, 'spec': str(spec.path), 'spec_sha256': spec.digest,
            'parameters': [k for a in spec.axes for k in a.keys],
            'sampled': list(spec.random), 'seeds': spec.seeds,
            'samples': spec.samples, 'metrics': list(spec.metrics)}

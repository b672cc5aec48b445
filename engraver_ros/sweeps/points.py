"""A sweep's points: every combination its spec names, each with its seed and its files.

The points are the product of the axes (each grid parameter, the zip lists, the random
samples) in spec order, each repeated ``seeds`` times (the repeat innermost). One
``numpy.random.SeedSequence`` of the sweep's entropy gives everything random: its first
child draws the random samples, its second spawns one child per point, whose first
32-bit word is the point's seed. So the points, their values and their seeds depend on
the spec and the entropy alone, never on the workers or the order runs finish.

Each point's values are written as a parameter file (``points/<index>.yaml`` in the
sweep's folder: ``engraver simulate --params-file`` of it reruns the point by hand) and
resolved with the base files by the strict rules, before any point runs.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.parameter_files import RunFiles, resolve_run_files
from ..core.params import ConfigError
from ..paths import config_file
from ..simulation import feed_override_of
from .spec import SweepError, SweepSpec

__all__ = ['Point', 'check_points', 'expand', 'point_file', 'point_path']


@dataclass(frozen=True)
class Point:
    """One run of the sweep."""

    index: int
    values: dict[str, Any]
    """Each varied parameter's value."""
    seed: int | None
    """The run's seed (None: the spec has no ``seeds``)."""


def _sample(spec: SweepSpec, sequence: np.random.SeedSequence) -> list[tuple[Any, ...]]:
    rng = np.random.default_rng(sequence)
    rows = []
    for _ in range(spec.samples):
        row: list[Any] = []
        for name, a, b in spec.random.values():
            if name == 'uniform':
                row.append(float(rng.uniform(a, b)))
            elif name == 'loguniform':
                row.append(float(np.exp(rng.uniform(np.log(a), np.log(b)))))
            elif name == 'normal':
                row.append(float(rng.normal(a, b)))
            else:
                row.append(int(rng.integers(int(a), int(b))))
        rows.append(tuple(row))
    return rows


def expand(spec: SweepSpec, entropy: int) -> list[Point]:
    """The sweep's points, in order (see the module's docstring)."""
    sampler, runs = np.random.SeedSequence(entropy).spawn(2)
    axes: list[tuple[tuple[str, ...], Sequence[tuple[Any, ...]]]] = [
        (a.keys, a.values) for a in spec.axes]
    if spec.random:
        axes.append((tuple(spec.random), _sample(spec, sampler)))
    combos = list(itertools.product(*(values for _, values in axes)))
    repeats = max(spec.seeds, 1)
    children = runs.spawn(len(combos) * repeats)
    points = []
    for i, combo in enumerate(combos):
        values: dict[str, Any] = {}
        for (keys, _), step in zip(axes, combo, strict=True):
            values.update(zip(keys, step, strict=True))
        for r in range(repeats):
            index = i * repeats + r
            seed = int(children[index].generate_state(1)[0]) if spec.seeds else None
            points.append(Point(index, values, seed))
    return points


def _nested(values: Mapping[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for key, value in values.items():
        node = tree
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def point_path(folder: Path, point: Point) -> Path:
    """Where the point's parameter file is in ``folder`` (:func:`point_file` writes it)."""
    return folder / f'{point.index:05d}.yaml'


def point_file(folder: Path, point: Point) -> Path:
    """Write the point's values as a parameter file in ``folder``; its path."""
    folder.mkdir(parents=True, exist_ok=True)
    path = point_path(folder, point)
    text = yaml.safe_dump({'/**': {'ros__parameters': _nested(point.values)}},
                          default_flow_style=None, sort_keys=False)
    path.write_text(f'# sweep point {point.index}: the base files, then this one\n{text}')
    return path


def _blame(spec: SweepSpec, point: Point, err: Exception) -> str:
    """The spec line of the parameter an error names (else of the first varied one)."""
    text = str(err)
    key = next((k for k in point.values if k in text), next(iter(point.values), None))
    values = ', '.join(f'{k} = {v!r}' for k, v in point.values.items())
    return f'{spec.where(key)}: point {point.index} ({values}): {err}'


def _whole(value: Any) -> bool:
    flat = value if isinstance(value, list) else [value]
    return bool(flat) and all(isinstance(v, int) and not isinstance(v, bool) for v in flat)


def _decimal(value: Any) -> bool:
    flat = value if isinstance(value, list) else [value]
    return bool(flat) and all(isinstance(v, float) for v in flat)


def _typed(spec: SweepSpec, key: str, value: Any, base: Any) -> Any:
    """``value`` of the type the base files give ``key`` (a ROS parameter keeps its type:
    1000 where the nodes declare a double is refused by them)."""
    if not _whole(value):
        return value
    if base is None:
        raise SweepError(f'{spec.where(key)}: {key}: the base files give it no value, so '
                         f'whether it is a whole number or a decimal is not known: write '
                         f'{value!r} as decimals (1000.0) or give it in a base file')
    if _decimal(base):
        return [float(v) for v in value] if isinstance(value, list) else float(value)
    return value


def _resolve(spec: SweepSpec, *extra: Path) -> RunFiles:
    """The run files of the spec's base, then ``extra``, as `engraver simulate` resolves them
    (with ``base: program``, as ``--program``: its parameter file after the base's files,
    and the program's scenario file unless the base names one).

    Raises:
        ConfigError: a file is refused; ProgramError: the program file does not exist.
    """
    from ..nc.run import program_run_files

    files, scenario, program = program_run_files(spec.program, spec.params_files,
                                                 spec.scenario)
    try:
        return resolve_run_files([*files, *map(str, extra)], find=config_file,
                                 machine=spec.machine, scenario=scenario, law=spec.law,
                                 command='simulate', set_by={'rate_hz': 'base: rate_hz'})
    finally:
        if program is not None:
            program.unlink(missing_ok=True)


def _base_values(spec: SweepSpec) -> dict[str, Any]:
    """Every value the base files give, over the nodes (the same key has one value)."""
    from ..nc.lexer import ProgramError
    from ..nc.profile import PlanError
    from ..nc.run import load_program_run

    try:
        run = _resolve(spec)
        if run.scenario.is_program:  # read and planned once: a bad program stops the sweep
            load_program_run(run.scenario.trajectory, run.machine, spec.rate_hz,
                             mode=run.machine.kinematics)
    except (ConfigError, ProgramError, PlanError) as err:
        raise SweepError(f'{spec.where("base")}: base: {err}') from err
    return {k: v for node in run.values.values() for k, v in node.items()}


def check_points(spec: SweepSpec, points: Sequence[Point], folder: Path
                 ) -> list[tuple[Point, RunFiles]]:
    """Each point, its values of the types the base files give them, with its run files,
    resolved and checked by the strict rules (the base files, then the point's own file in
    ``folder``).

    Raises:
        SweepError: a base file or a point's value is refused (the spec's line of the
            parameter, the point and the reason), a whole number is given for a key the
            base files do not give, or ``seeds`` for a run whose disturbance takes no seed.
    """
    base_values = _base_values(spec)
    out = []
    for given in points:
        values = {k: _typed(spec, k, v, base_values.get(k)) for k, v in given.values.items()}
        point = Point(given.index, values, given.seed)
        try:
            run = _resolve(spec, point_file(folder, point))
        except ConfigError as err:
            raise SweepError(_blame(spec, point, err)) from err
        try:
            feed_override_of(run)
        except ConfigError as err:
            raise SweepError(_blame(spec, point, err)) from err
        kind = run.scenario.disturbance.get('type')
        if spec.seeds and kind != 'uniform_random':
            raise SweepError(f'{spec.where("seeds")}: seeds: point {point.index}\'s '
                             f'disturbance ({kind}) takes no seed: every seed would give the '
                             'same run')
        out.append((point, run))
    return out

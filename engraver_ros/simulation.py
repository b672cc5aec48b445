"""The one-process loop of a run's files (no ROS graph): what `engraver simulate` runs and
what each point of a sweep runs.

The loop is bit for bit the six-node graph's lockstep run of the same files (docs/graph.md):
the same reference (the scenario's path or the part program's plan), the same law, plant
and disturbance. :func:`run_data` gives its samples in the form the analysis reads from a
bag (:class:`~engraver_ros.analysis.series.RunData`), so a run's metrics are computed the
same way whether it ran here or through the graph.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core import ConfigError, MachineParams, Scenario, Trajectory, simulate
from .core.parameter_files import RunFiles

__all__ = ['LoopRun', 'run_data', 'run_loop']


@dataclass(frozen=True)
class LoopRun:
    """One run of the loop: what ran and its samples."""

    machine: MachineParams
    """The machine (its kinematics as run)."""
    law: str
    """The law's name."""
    scenario: Scenario
    rate_hz: float
    """Step rate [Hz]."""
    duration_s: float
    """The run's length [s] (a program's end when its scenario gives none)."""
    trajectory: Trajectory
    disturbance: Any
    """The disturbance as built (with its seed)."""
    result: Any
    """A :class:`~engraver_ros.core.simulate.SimulationResult` (head_only) or a
    :class:`~engraver_ros.core.machine_simulate.MachineSimulationResult`."""
    cut: Any
    """The workpiece's cut (None without a workpiece)."""


def _path(machine: MachineParams, scenario: Scenario, rate_hz: float
          ) -> tuple[Trajectory, Any, Any, float]:
    """The reference, the tool reference (a program's tilts, else None: a vertical tool),
    the workpiece's cut (None without one) and the duration [s] of the run."""
    duration_s = scenario.duration_s
    tool: Any = None
    cut: Any = None
    spec = scenario.workpiece_spec
    if scenario.is_program:
        from .nc.run import cut_run, load_program_run

        program = load_program_run(scenario.trajectory, machine, rate_hz, mode=machine.kinematics)
        trajectory: Trajectory = program.path
        tool = program.path.tool_sample
        duration_s = duration_s or program.end_s
        if spec is not None:
            try:
                cut = cut_run(spec, program, machine, rate_hz)
            except ValueError as err:
                raise ConfigError(f'scenario.workpiece: {err}') from err
    else:
        kin_tip = (0.0, 0.0, -(machine.home_zp_m + machine.tool_length_m))
        trajectory = scenario.make_trajectory(start_m=kin_tip)
    return trajectory, tool, cut, duration_s


def run_loop(run: RunFiles, *, law: str | None = None, rate_hz: float = 1000.0,
             substeps: int = 1, seed: int | None = None, kinematics: str | None = None,
             before: Any = None) -> LoopRun:
    """Run the loop of ``run``'s machine, controller and scenario.

    Args:
        run: The resolved files (:func:`~engraver_ros.core.parameter_files.resolve_run_files`).
        law: The law (None: the controller file's).
        rate_hz: Step rate [Hz].
        substeps: Integrator substeps per step.
        seed: The random disturbance's seed (None: the scenario's).
        kinematics: head_only or tcp (None: the machine's).
        before: Called with the :class:`LoopRun` fields known before the loop runs
            (machine, law, trajectory, disturbance, duration) as keyword arguments, e.g.
            to print a banner.

    Raises:
        ConfigError: the scenario's workpiece or program cannot be set up.
        PlantDivergedError, WorkspaceError, CutAlarm: the run failed (the plant's reason).
    """
    machine, config, scenario = run.machine, run.controller, run.scenario
    if kinematics is not None:
        machine = dataclasses.replace(machine, kinematics=kinematics)
    head_law = config.make_law(machine, law)
    trajectory, tool, cut, duration_s = _path(machine, scenario, rate_hz)
    disturbance = scenario.make_disturbance(seed=seed)
    if before is not None:
        before(machine=machine, law=head_law, trajectory=trajectory, disturbance=disturbance,
               duration_s=duration_s)
    result: Any
    if machine.kinematics == 'head_only':
        result = simulate(machine, head_law, trajectory, duration_s, rate_hz=rate_hz,
                          disturbance=disturbance, substeps=substeps, cut=cut)
    else:
        from .core.machine_simulate import simulate_machine, tool_trajectory

        result = simulate_machine(machine, config.make_machine_law(machine, law),
                                  tool or tool_trajectory(trajectory), duration_s,
                                  rate_hz=rate_hz, mode=machine.kinematics, substeps=substeps,
                                  disturbance=disturbance, cut=cut)
    return LoopRun(machine, head_law.name, scenario, rate_hz, duration_s, trajectory,
                   disturbance, result, cut)


def run_data(loop: LoopRun) -> Any:
    """The loop's samples as the analysis reads a bag of the same run
    (:class:`~engraver_ros.analysis.series.RunData`): the same arrays, the gantry 0 in
    head_only (clamped), the identity the analysis takes from a bag's custom_data.

    A run with a part program or a workpiece is not given here yet (its contour and
    engraving figures come from a bag's custom_data): ValueError.
    """
    from .analysis.series import RunData

    if loop.scenario.is_program or loop.cut is not None:
        raise ValueError('a run with a part program or a workpiece: its metrics are '
                         'computed from a bag (engraver bringup, then engraver analyze)')
    r = loop.result
    n = r.time_s.size
    if loop.machine.kinematics == 'head_only':  # the head's loop (run_loop): no gantry joints
        gantry, gantry_forces = np.zeros((n, 2)), np.zeros((n, 2))
        tilts, tilt_reference = None, np.zeros((n, 2))
        disturbance = r.tip_force
    else:
        gantry, gantry_forces = r.joints[:, :2], r.efforts[:, :2]
        tilts, tilt_reference = r.tilts, np.nan_to_num(r.tilt_reference, nan=0.0)
        disturbance = None
    custom = {'law': loop.law, 'scenario': loop.scenario.name, 'rate_hz': repr(loop.rate_hz),
              'mode': 'lockstep',
              'machine': json.dumps({'kinematics': loop.machine.kinematics})}
    return RunData(time_s=r.time_s, tip_reference=r.tip_reference, tip=r.tip,
                   rod_forces=r.rod_forces, rod_lengths=r.rod_lengths, gantry=gantry,
                   gantry_forces=gantry_forces, tilts=tilts, tilt_reference=tilt_reference,
                   custom_data=custom, disturbance_force=disturbance)

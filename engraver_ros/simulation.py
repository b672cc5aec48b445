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
    program: Any = None
    """The part program's run (:class:`~engraver_ros.nc.run.ProgramRun`; None: none)."""


def _path(machine: MachineParams, scenario: Scenario, rate_hz: float, feed_override: float,
          program_text: str | None) -> tuple[Trajectory, Any, Any, float, Any]:
    """The reference, the tool reference (a program's tilts, else None: a vertical tool),
    the workpiece's cut (None without one), the duration [s] of the run and the program's
    run (None without one; its text ``program_text``, None: read from its file), its feeds
    scaled by ``feed_override`` from the start."""
    duration_s = scenario.duration_s
    tool: Any = None
    cut: Any = None
    program: Any = None
    spec = scenario.workpiece_spec
    if scenario.is_program:
        from .nc.run import cut_run, load_program_run

        program = load_program_run(scenario.trajectory, machine, rate_hz, mode=machine.kinematics,
                                   text=program_text)
        if feed_override != 1.0:  # as the trajectory generator takes it at the start
            program.path.set_feed_scale(0.0, feed_override)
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
    return trajectory, tool, cut, duration_s, program


def feed_override_of(run: RunFiles) -> float:
    """The run's ``feed_override`` [-] (the trajectory generator's parameter, which the
    loop takes as the generator does at the start; 1.0 when no file sets it, the node's
    default).

    Raises:
        ConfigError: not a decimal number, outside the planner's range, or set (not 1.0)
            for a run without a part program, as the node refuses it.
    """
    from .nc.planner import FEED_SCALE_RANGE

    value = run.values.get('trajectory_generator', {}).get('feed_override', 1.0)
    lo, hi = FEED_SCALE_RANGE
    if isinstance(value, bool) or not isinstance(value, float) or not lo <= value <= hi:
        raise ConfigError(f'feed_override must be a decimal number from {lo} to {hi} '
                          f'(1.0, not 1), got {value!r}')
    if value != 1.0 and not run.scenario.is_program:
        raise ConfigError(f'feed_override = {value!r} needs a program trajectory '
                          '(scenario.trajectory.type: program)')
    return value


def run_loop(run: RunFiles, *, law: str | None = None, rate_hz: float = 1000.0,
             substeps: int = 1, seed: int | None = None, kinematics: str | None = None,
             before: Any = None, program_text: str | None = None) -> LoopRun:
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
        program_text: the part program's text (None: read from the scenario's file).

    Raises:
        ConfigError: the scenario's workpiece or program cannot be set up, or a feed
            override without a program or out of its range.
        PlantDivergedError, WorkspaceError, CutAlarm: the run failed (the plant's reason).
    """
    machine, config, scenario = run.machine, run.controller, run.scenario
    if kinematics is not None:
        machine = dataclasses.replace(machine, kinematics=kinematics)
    head_law = config.make_law(machine, law)
    trajectory, tool, cut, duration_s, program = _path(
        machine, scenario, rate_hz, feed_override_of(run), program_text)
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
                   disturbance, result, cut, program)


def run_data(loop: LoopRun) -> Any:
    """The loop's samples as the analysis reads a bag of the same run
    (:class:`~engraver_ros.analysis.series.RunData`): the same arrays, the gantry 0 in
    head_only (clamped), and what the analysis takes from a bag's custom_data and
    nc/status (the machine, the program's text and each step's line, the workpiece), so
    that a program's contour and a workpiece's engraving are measured as from the bag.
    """
    from .analysis.series import RunData

    r = loop.result
    n = r.time_s.size
    if loop.machine.kinematics == 'head_only':  # the head's loop (run_loop): no gantry joints
        gantry, gantry_forces = np.zeros((n, 2)), np.zeros((n, 2))
        tilts, tilt_reference = None, np.zeros((n, 2))
        disturbance = r.tip_force
    else:
        gantry, gantry_forces = r.joints[:, :2], r.efforts[:, :2]
        tilts, tilt_reference = r.tilts, np.nan_to_num(r.tilt_reference, nan=0.0)
        disturbance = r.applied_force
    return RunData(time_s=r.time_s, tip_reference=r.tip_reference, tip=r.tip,
                   rod_forces=r.rod_forces, rod_lengths=r.rod_lengths, gantry=gantry,
                   gantry_forces=gantry_forces, tilts=tilts, tilt_reference=tilt_reference,
                   custom_data=_custom_data(loop), disturbance_force=disturbance,
                   cutting_force=r.cutting_force, status=_status(loop))


def _custom_data(loop: LoopRun) -> dict[str, str]:
    """The custom_data keys a bag of the run holds that the analysis reads (the recorder
    writes them from the plant's report and the first nc/status)."""
    custom = {'law': loop.law, 'scenario': loop.scenario.name, 'rate_hz': repr(loop.rate_hz),
              'mode': 'lockstep',
              'machine': json.dumps(loop.machine.as_parameters(), default=list)}
    if loop.cut is not None:
        custom['workpiece'] = json.dumps(loop.scenario.workpiece, default=list)
    if loop.program is not None:
        program = loop.program.program
        custom.update({'program': program.file, 'program_sha256': program.sha256,
                       'work_offset_m': json.dumps([float(x) for x in program.work_offset_m]),
                       'program_text': program.text})
    return custom


def _status(loop: LoopRun) -> tuple[tuple[int, int], ...]:
    """Each step's program line as nc/status gives it ((stamp [ns], line), a status at
    each change of line: the analysis takes the newest at or before a sample)."""
    if loop.program is None:
        return ()
    from .contract import step_stamp

    out: list[tuple[int, int]] = []
    for k in range(loop.result.time_s.size):
        line = loop.program.status(k / loop.rate_hz).line
        if not out or out[-1][1] != line:
            out.append((step_stamp(k, loop.rate_hz), line))
    return tuple(out)

"""The 5-axis runs of docs/results.md: the shipped tcp programs under the three laws.

Each run is the one-process lockstep loop (:func:`~engraver_ros.core.machine_simulate.
simulate_machine`), which the graph equals bit for bit in tcp (test/graph/test_machine_graph.py
checks a tilting program with a disturbance through the six nodes), so the figures are
those a bringup of the same files gives, in a fraction of its wall time.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import load_controller_config, load_machine_params
from ..core.machine_simulate import MachineSimulationResult, simulate_machine, tool_axis_angle
from ..nc.distance import path_distance, programmed_path
from ..nc.run import load_program_run
from ..paths import config_file, program_file

__all__ = ['MACHINE_PROGRAMS', 'MachineRun', 'machine_runs', 'machine_section']

#: The 5-axis study: (program, what it shows).
MACHINE_PROGRAMS: tuple[tuple[str, str], ...] = (
    ('chamfer_lettering.ngc',
     'lettering on a 20-degree chamfer, the tool normal to it (A = 20 deg)'),
    ('wide_engraving.ngc',
     'a 460 x 350 mm frame and text, beyond the head\'s reach (vertical tool)'),
)
LAWS = ('computed_torque', 'pd_gravity', 'pd')


@dataclass(frozen=True)
class MachineRun:
    """One program under one law, tcp, 1 kHz, lockstep: its figures (SI units)."""

    program: str
    law: str
    duration_s: float
    contour_rms_m: float
    contour_max_m: float
    tool_axis_rms_rad: float
    tool_axis_max_rad: float
    gantry_force_max_n: float
    rod_force_min_n: float
    rod_force_max_n: float
    gantry_travel_m: tuple[float, float]
    """Largest |x_g|, |y_g| reached [m]."""
    wall_s: float


def _run(program: str, law: str) -> tuple[MachineSimulationResult, MachineRun]:
    machine = dataclasses.replace(load_machine_params(config_file('machine.yaml')),
                                  kinematics='tcp')
    config = load_controller_config(config_file(f'{law}.yaml'))
    path = program_file(program)
    planned = load_program_run({'file': str(path)}, machine, 1000.0, mode='tcp')
    steps = round(planned.end_s * 1000.0)
    t0 = time.perf_counter()
    result = simulate_machine(machine, config.make_machine_law(machine), planned.path.tool_sample,
                              steps / 1000.0, mode='tcp')
    wall = time.perf_counter() - t0
    contour = path_distance(result.tip, programmed_path(planned.program))
    angle = tool_axis_angle(result.tilt_reference, result.tilts)
    return result, MachineRun(
        program=program, law=law, duration_s=steps / 1000.0,
        contour_rms_m=float(np.sqrt(np.mean(contour ** 2))), contour_max_m=float(contour.max()),
        tool_axis_rms_rad=float(np.sqrt(np.mean(angle ** 2))),
        tool_axis_max_rad=float(angle.max()),
        gantry_force_max_n=float(np.abs(result.efforts[:, :2]).max()),
        rod_force_min_n=float(result.rod_forces.min()),
        rod_force_max_n=float(result.rod_forces.max()),
        gantry_travel_m=(float(np.abs(result.joints[:, 0]).max()),
                         float(np.abs(result.joints[:, 1]).max())),
        wall_s=wall)


def machine_runs(progress: bool = True) -> list[MachineRun]:
    """Every program of :data:`MACHINE_PROGRAMS` under every law (about 2 min on one core)."""
    runs = []
    for program, _ in MACHINE_PROGRAMS:
        for law in LAWS:
            _, run = _run(program, law)
            if progress:
                print(f'  5-axis {program} {law}: {run.duration_s:.1f} s in {run.wall_s:.1f} s')
            runs.append(run)
    return runs


def machine_section(runs: list[MachineRun] | None = None) -> list[str]:
    """The markdown section of the 5-axis runs (lines, ending with a blank one)."""
    runs = machine_runs() if runs is None else runs
    lines = [
        '## 4. The whole 5-DOF machine: 5-axis programs (tcp)',
        '',
        'The gantry and the head together (`machine.kinematics: tcp`, docs/model.md section 8):',
        'the shipped part programs, planned within every joint\'s limits (docs/nc.md), run in',
        'lockstep at 1 kHz with each law\'s gains from its law file (rods: the paper\'s; gantry:',
        '`gantry_kp`, `gantry_kd`), no disturbance. Contour error: the true tip\'s distance from',
        'the programmed path; tool axis: the angle between the programmed and the true tool',
        'axis. Computed by `engraver_ros.studies.machine` with the one-process loop, which the',
        'graph equals bit for bit in tcp (test_machine_graph); `engraver bringup --kinematics',
        'tcp --program chamfer_lettering.ngc` gives the computed-torque row\'s figures.',
        '',
    ]
    for program, what in MACHINE_PROGRAMS:
        lines += [f'**{program}**: {what}.', '',
                  '| law | run [s] | contour RMS [mm] | contour max [mm] | tool axis RMS [mrad] '
                  '| tool axis max [mrad] | gantry force max [N] | rod forces [N] '
                  '| gantry reach x, y [mm] |',
                  '| --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        for r in (r for r in runs if r.program == program):
            lines.append(
                f'| {r.law} | {r.duration_s:.2f} | {r.contour_rms_m * 1e3:.4f} | '
                f'{r.contour_max_m * 1e3:.4f} | {r.tool_axis_rms_rad * 1e3:.4f} | '
                f'{r.tool_axis_max_rad * 1e3:.4f} | {r.gantry_force_max_n:.0f} | '
                f'{r.rod_force_min_n:.0f} .. {r.rod_force_max_n:.0f} | '
                f'{r.gantry_travel_m[0] * 1e3:.0f}, {r.gantry_travel_m[1] * 1e3:.0f} |')
        lines.append('')
    lines += [
        'Computed torque with the exact 5x5 model follows the programs to a few hundredths of a',
        'millimetre and of a milliradian (with an exact model the error comes from the 1 kHz',
        'loop\'s zero-order hold alone; it is not broken down further here). PD with gravity',
        'compensation, a decoupled law without the coupled inertia, lags by millimetres. Plain',
        'PD sags under the head\'s weight by G/Kp per rod with the paper\'s Kp = 2000 N/m (over',
        '0.1 m), and the unequal sags tilt the tool: the paper\'s PD gains cannot engrave.',
        '',
    ]
    return lines


def splice_section(text: str, section: list[str],
                   marker: str = '## 4. The whole 5-DOF machine') -> str:
    """``text`` (docs/results.md) with the section whose heading starts with ``marker``
    put (or replaced) before "## Reproduce" (default: the 5-axis section)."""
    before = text.split(marker, 1)[0] if marker in text else text.split('## Reproduce', 1)[0]
    reproduce = '## Reproduce' + text.split('## Reproduce', 1)[1]
    return before + '\n'.join(section) + '\n' + reproduce


def main(argv: Any = None) -> int:
    """``python -m engraver_ros.studies.machine [docs/results.md]``: rewrite the section."""
    import sys
    from pathlib import Path

    args = sys.argv[1:] if argv is None else list(argv)
    docs = Path(args[0] if args else 'docs/results.md')
    docs.write_text(splice_section(docs.read_text(encoding='utf-8'), machine_section()),
                    encoding='utf-8')
    print(f'wrote the 5-axis section of {docs}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

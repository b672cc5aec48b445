"""A part program as a run's trajectory: read, interpret, plan; the run's end and status."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.cutter import CutRun, Cutter
from ..core.kinematics import Kinematics
from ..core.machine_kinematics import MODES
from ..core.parameter_files import write_parameter_file
from ..core.params import MachineParams
from ..core.validate import positive, vec3
from ..core.workpiece import WorkpieceSpec, ZMap
from ..paths import program_file
from .config import InterpreterConfig
from .interpreter import load_program, parse_program
from .lexer import ProgramError
from .moves import Dwell, Program
from .planner import PlannedPath, plan_program
from .profile import PlanError
from .spindle import SpindleTimeline

__all__ = ['DEFAULT_SETTLE_S', 'DEFAULT_WORK_OFFSET_M', 'PROGRAM_KEYS', 'PROGRAM_SCENARIO',
           'NcStatus', 'ProgramRun', 'load_program_run', 'program_parameter_file',
           'program_parameters', 'program_run_files']

#: scenario.trajectory.* keys of ``type: program``.
PROGRAM_KEYS = ('file', 'work_offset_m', 'settle_s')
#: G54 by default: program zero on the head's axis at the paper's working depth [m].
DEFAULT_WORK_OFFSET_M = (0.0, 0.0, -0.5)
#: Time the run goes on at the program's last point after its motion ends [s].
DEFAULT_SETTLE_S = 0.5

#: The scenario file a program run starts from (`engraver bringup --program`).
PROGRAM_SCENARIO = 'program.yaml'

#: States of nc/status: moving, dwelling (G4), held (feed hold), done (the motion has
#: ended and the machine settles), finished (the run's end: the plant stops there),
#: unfinished (the run's end came before the program's: a feed override or hold).
STATES = ('running', 'dwell', 'held', 'done', 'finished', 'unfinished')


@dataclass(frozen=True)
class NcStatus:
    """What the program is doing at one sample time."""

    line: int
    """The program line being executed (0 before the first move)."""
    state: str
    text: str
    """That line's text."""
    feed_scale: float


class ProgramRun:
    """A planned program, plus the settling time that ends the run after it."""

    def __init__(self, program: Program, path: PlannedPath, settle_s: float) -> None:
        self.program = program
        self.path = path
        self.settle_s = settle_s
        self._texts = {m.source.line: m.source.text for m in program.moves}
        self._dwells = [i for i, m in enumerate(program.moves) if isinstance(m, Dwell)]

    @property
    def end_s(self) -> float:
        """Sim time of the run's end [s]: the motion's end plus the settling time (inf
        while held)."""
        return self.path.duration_s + self.settle_s

    def status(self, t: float) -> NcStatus:
        """The program's status at time ``t`` [s]."""
        path = self.path
        scale = path.feed_scale
        if t >= self.end_s:
            return NcStatus(self.program.end_line, 'finished', '', scale)
        if t >= path.duration_s:
            return NcStatus(self.program.end_line, 'done', '', scale)
        k, s, v, _ = path.path_state(t)  # once: the generator asks at every step
        line = 0 if k < 0 else self.program.moves[path.segments[k].move].source.line
        state = 'running'
        if v == 0.0:  # only a tip at rest can be held or dwelling
            if path.held and path.resting(t):
                state = 'held'
            elif path.dwelling(t):
                state = 'dwell'
                line = self._dwell_line(k, s)
        return NcStatus(line, state, self._texts.get(line, ''), scale)


    def _dwell_line(self, k: int, s: float) -> int:
        """The line of the dwell the tip rests in at position ``s`` of segment ``k``: the
        last one before the segment it rests at the start of (or the first after the one
        it ends)."""
        move = self.path.segments[k].move
        if s == 0.0:
            before = [i for i in self._dwells if i < move]
            index = before[-1] if before else self._dwells[0]
        else:
            after = [i for i in self._dwells if i > move]
            index = after[0] if after else self._dwells[-1]
        return self.program.moves[index].source.line


def machine_interpreter_config(machine: MachineParams, work_offset_m: Any,
                               mode: str = 'head_only') -> InterpreterConfig:
    """The interpreter's view of ``machine`` in kinematic ``mode``: the start at the home
    tip, G54 = ``work_offset_m`` [m], the tool table, the G64 tolerance, and in tcp the A
    and B axes with their tilt limit."""
    kin = Kinematics(machine)
    start = kin.pose_to_tip(kin.home_pose())
    return InterpreterConfig(start_m=tuple(float(x) for x in start),  # type: ignore[arg-type]
                             work_offset_m=tuple(float(x) for x in work_offset_m),  # type: ignore[arg-type]
                             tool_offsets_m=machine.tool_length_offsets_m,
                             tool_numbers=machine.tool_numbers,
                             tolerance_m=machine.path_tolerance_m,
                             axes='XYZAB' if mode == 'tcp' else 'XYZ',
                             tilt_max_rad=machine.tilt_max_rad if mode == 'tcp' else None)


def load_program_run(spec: Mapping[str, Any], machine: MachineParams, rate_hz: float,
                     mode: str = 'head_only', text: str | None = None) -> ProgramRun:
    """Read, interpret and plan the program of a ``type: program`` trajectory.

    Args:
        spec: ``file`` (a path, or a name in config/programs), ``work_offset_m`` (G54:
            program zero in base_link [m]) and ``settle_s`` [s].
        machine: the machine (its limits, tool table and home pose: the program starts
            with the tip at home).
        rate_hz: the control rate [Hz] (the planner's period).
        mode: the kinematics the program is read and planned for: 'head_only' (axes X Y
            Z, the gantry at home) or 'tcp' (axes X Y Z A B, the gantry and the head; A/B
            beyond the machine's tilt_max_rad are errors).
        text: the program's text, as read from ``file`` (None: read it now); a sweep's
            worker, maybe on another machine, gets it with its point.

    Raises:
        ValueError: an unknown key, mode or a bad value (named); ProgramError (the file,
            line and column) or PlanError (the file and line): the program is wrong.
    """
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    unknown = sorted(set(spec) - set(PROGRAM_KEYS) - {'type'})
    if unknown:
        raise ValueError(f'trajectory.{unknown[0]}: not a key of a program trajectory '
                         f'(keys: {", ".join(PROGRAM_KEYS)})')
    name = spec.get('file', '')
    if not isinstance(name, str) or not name:
        raise ValueError('trajectory.file: a program trajectory needs a program file')
    offset = vec3(spec.get('work_offset_m', DEFAULT_WORK_OFFSET_M), 'trajectory.work_offset_m')
    settle = positive(spec.get('settle_s', DEFAULT_SETTLE_S), 'trajectory.settle_s',
                      allow_zero=True)
    config = machine_interpreter_config(machine, offset, mode)
    if text is None:
        try:
            path = program_file(name).resolve()
        except FileNotFoundError as err:
            raise ProgramError(name, 0, 0, '', str(err)) from err
        program = load_program(path, config)
    else:
        program = parse_program(text, config, name)
    planned = plan_program(program, machine, 1.0 / positive(rate_hz, 'rate_hz'), mode)
    if not math.isfinite(planned.duration_s):
        raise PlanError(f'{program.file}: the planned motion has no end')
    return ProgramRun(program, planned, settle)


def cut_run(spec: WorkpieceSpec, run: ProgramRun, machine: MachineParams, rate_hz: float,
            line_of_step: Callable[[int], int] | None = None) -> CutRun:
    """The cut of ``run`` on the stock ``spec`` asks, under the program's work offset,
    with the machine's tool table and the spindle of each step's program line.

    Args:
        line_of_step: the program line at step k; None: the planned status's
            (``run.status(k / rate_hz)``, the one-process loop's; the plant takes it from
            nc/status, which the trajectory generator fills from the same status).    """
    stock = spec.stock(run.program.work_offset_m)
    cutter = Cutter(ZMap(stock, spec.cell_m), spec.material, machine.tool_table)
    lines = line_of_step or (lambda k: run.status(k / rate_hz).line)
    return CutRun(cutter, lines, SpindleTimeline(run.program).at, rate_hz)


def program_run_files(program: str | None, params_files: Sequence[str], scenario: str | None
                      ) -> tuple[list[str], str | None, Path | None]:
    """The parameter files and the scenario file of a run of ``program`` as ``--program``
    gives them: the program's parameter file after ``params_files``, and the scenario file
    PROGRAM_SCENARIO unless ``scenario`` names one; and that parameter file (temporary: the
    caller removes it). Without a program: the files and the scenario as given, no file.

    Raises:
        ProgramError: the program file does not exist (line 0).
    """
    if program is None:
        return list(params_files), scenario, None
    tmp = program_parameter_file(program)
    return [*params_files, str(tmp)], scenario or PROGRAM_SCENARIO, tmp


def program_parameter_file(program: str) -> Path:
    """A temporary parameter file of :func:`program_parameters` (the caller removes it).

    Raises:
        ProgramError: the program file does not exist (line 0).
    """
    return write_parameter_file(program_parameters(program), 'engraver_program_')


def program_parameters(program: str) -> dict[str, Any]:
    """The parameter-file content that runs ``program`` (a path, or a name in
    config/programs): ``scenario.name`` and ``scenario.trajectory`` type and file.

    Raises:
        ProgramError: the program file does not exist (line 0).
    """
    try:
        path = program_file(program).resolve()
    except FileNotFoundError as err:
        raise ProgramError(program, 0, 0, '', str(err)) from err
    return {'/**': {'ros__parameters': {'scenario': {
        'name': path.stem, 'trajectory': {'type': 'program', 'file': str(path)}}}}}

"""The spindle along a program, line by line (no graph)."""

from __future__ import annotations

import math

from engraver_ros.core import MachineParams
from engraver_ros.core.cutter import Spindle
from engraver_ros.nc.config import InterpreterConfig
from engraver_ros.nc.interpreter import parse_program
from engraver_ros.nc.run import load_program_run
from engraver_ros.nc.spindle import STOPPED, SpindleTimeline

RPM = math.pi / 30.0
CONFIG = InterpreterConfig(tool_offsets_m=(0.0, 0.01), tool_numbers=(1, 2))


def test_each_line_runs_with_the_tool_and_the_spindle_of_the_lines_before_it() -> None:
    text = ('G21 G90\n'          # 1
            'T1 M6\n'            # 2
            'S12000 M3\n'        # 3
            'G1 X1 F100\n'       # 4
            'M5\n'               # 5
            'T2 M6 S6000 M4\n'   # 6: M6 before M4 in the block
            'G1 X2\n'            # 7
            'M2\n')              # 8
    timeline = SpindleTimeline(parse_program(text, CONFIG))
    assert timeline.at(0) == STOPPED and timeline.at(1) == STOPPED
    assert timeline.at(2) == Spindle(1, 0.0, 'off')
    assert timeline.at(4) == Spindle(1, 12000 * RPM, 'cw')
    assert timeline.at(5) == Spindle(1, 12000 * RPM, 'off')
    assert timeline.at(7) == Spindle(2, 6000 * RPM, 'ccw')
    assert timeline.at(8) == Spindle(2, 6000 * RPM, 'off')  # M2 stops it
    assert timeline.at(10_000) == timeline.at(8)


def test_the_shipped_engraving_cuts_with_tool_1_at_18000_rpm() -> None:
    machine = MachineParams()
    run = load_program_run({'file': 'engraving_text.ngc', 'work_offset_m': [0.0, 0.0, -0.5],
                            'settle_s': 0.5}, machine, 1000.0, 'head_only')
    timeline = SpindleTimeline(run.program)
    moves = [m for m in run.program.moves if hasattr(m, 'end_m')]
    for move in moves:
        assert timeline.at(move.source.line) == Spindle(1, 18000 * RPM, 'cw')

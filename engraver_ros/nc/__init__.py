"""The NC layer: RS-274/NGC part programs -> canonical moves -> a planned tip motion.

- ``codes``: the G and M codes and their modal groups, by name (LinuxCNC's).
- ``lexer``: a line of text -> its words; ProgramError.
- ``moves``: the canonical moves and Program.
- ``config``: InterpreterConfig, the machine and set-up a program is read against; units.
- ``modal``: ModalState, what is in force while a program is read, and its look-ups.
- ``words``: a block's words sorted by modal group and letter, and the checks of their use.
- ``motion``: a block's G0, G1, G2 or G3 as canonical moves.
- ``interpreter``: parse_program, load_program: a program block by block, in phases.
- ``vectors``: Vec3 and its arithmetic in plain floats.
- ``geometry``: the path primitives (lines, helical arcs, rotary moves) by arc length.
- ``blend``: corner blends within the G64 tolerance.
- ``joints``: JointModel, the joints a tip path moves (head_only or tcp) and the workspace.
- ``bounds``: each primitive's speed, acceleration and jerk bounds through the joints.
- ``profile``: the jerk-limited profiles (S-curves, ruckig); PlanError.
- ``segments``: the planner's steps 1-2: blended primitives, bounds, junctions.
- ``schedule``: the planner's steps 3-4: junction speeds and the pieces in time order.
- ``planner``: PlannedPath, plan_program: sampling and re-timing (feed override, hold).
- ``distance``: the distance of points to the programmed path.
- ``rods``: the rods' motion along a tip path.
- ``spindle``: SpindleTimeline, the spindle and tool of each moment.
- ``run``: ProgramRun, a program read and planned for a machine, and its parameters.
- ``report``: ``engraver plan``: the plan report and figure.
- ``engrave``: engraving programs generated from text (Hershey fonts).
"""

from .blend import MIN_BLEND_RAD, blend_corner, corner_fillet
from .bounds import FD_STEP_M, ROD_MARGIN, SAMPLE_STEP_M, SAMPLE_STEP_RAD
from .codes import G, GGroup, M, MGroup
from .config import (
    ARC_RADIUS_TOLERANCE_MM,
    DEFAULT_CONFIG,
    ZERO_LENGTH_M,
    InterpreterConfig,
)
from .distance import path_distance, programmed_path
from .engrave import (
    chamfer_program,
    long_program,
    text_polylines_mm,
    text_program,
    wide_program,
)
from .geometry import Arc, Line, Primitive, Still, deflection_rad, eval_arcs, eval_lines
from .interpreter import load_program, parse_program
from .joints import JointModel
from .lexer import ProgramError, Word, lex_line
from .moves import (
    PATH_MODES,
    VERTICAL,
    ArcFeed,
    Dwell,
    Move,
    PathMode,
    Program,
    Source,
    SpindleChange,
    StraightFeed,
    ToolChange,
    ToolLoad,
    Traverse,
    Vec2,
)
from .planner import FEED_SCALE_RANGE, PlannedPath, plan_program
from .profile import PlanError
from .report import (
    PlanResult,
    PlanSamples,
    format_report,
    plan_report,
    plot_plan,
    run_plan,
    sample_plan,
)
from .rods import rod_motion_of_tips
from .run import (
    DEFAULT_SETTLE_S,
    DEFAULT_WORK_OFFSET_M,
    PROGRAM_KEYS,
    PROGRAM_SCENARIO,
    NcStatus,
    ProgramRun,
    load_program_run,
    program_parameter_file,
    program_parameters,
)
from .segments import Segment, SegmentPlan, build_segments
from .spindle import STOPPED, SpindleTimeline
from .vectors import Vec3

__all__ = [
    'ARC_RADIUS_TOLERANCE_MM', 'DEFAULT_CONFIG', 'DEFAULT_SETTLE_S', 'DEFAULT_WORK_OFFSET_M',
    'FD_STEP_M', 'FEED_SCALE_RANGE', 'MIN_BLEND_RAD', 'PATH_MODES', 'PROGRAM_KEYS',
    'PROGRAM_SCENARIO', 'ROD_MARGIN', 'SAMPLE_STEP_M', 'SAMPLE_STEP_RAD', 'STOPPED', 'VERTICAL',
    'ZERO_LENGTH_M', 'Arc', 'ArcFeed', 'Dwell', 'G', 'GGroup', 'InterpreterConfig', 'JointModel',
    'Line', 'M', 'MGroup', 'Move', 'NcStatus', 'PathMode', 'PlanError', 'PlanResult',
    'PlanSamples', 'PlannedPath', 'Primitive', 'Program', 'ProgramError', 'ProgramRun', 'Segment',
    'SegmentPlan', 'Source', 'SpindleChange', 'SpindleTimeline', 'Still', 'StraightFeed',
    'ToolChange', 'ToolLoad', 'Traverse', 'Vec2', 'Vec3', 'Word', 'blend_corner', 'build_segments',
    'chamfer_program', 'corner_fillet', 'deflection_rad', 'eval_arcs', 'eval_lines',
    'format_report', 'lex_line', 'load_program', 'load_program_run', 'long_program',
    'parse_program', 'path_distance', 'plan_program', 'plan_report', 'plot_plan',
    'program_parameter_file', 'program_parameters', 'programmed_path', 'rod_motion_of_tips',
    'run_plan', 'sample_plan', 'text_polylines_mm', 'text_program', 'wide_program',
]

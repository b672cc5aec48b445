"""The NC layer: RS-274/NGC part programs -> canonical moves -> a planned tip motion.

Each module is imported from where it is defined (no re-exports here: a node that reads a
program does not pay for the plan report's or the fonts' imports).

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

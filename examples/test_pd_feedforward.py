"""A user's integration test: their own controller in the loop of the emulated machine.

Needs only the installed package (its pytest plugin gives ``engraver_run``):

    pytest examples/test_pd_feedforward.py

A node given as a command line instead (``nodes=[[sys.executable, 'my_node.py']]``) is
started as a process on the run's domain, as from a terminal.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pd_feedforward_controller import PdFeedforwardController


def test_my_controller_tracks_the_paper_circle(engraver_run) -> None:  # type: ignore[no-untyped-def]
    """The user's PD controller (in-process) drives the machine for 0.6 s in lockstep; the
    package's other five nodes run in one process (composed: a third of their CPU; without
    it, five processes, as from five terminals: the same values)."""
    run = engraver_run(law='pd', replace=['controller'], nodes=[PdFeedforwardController],
                       duration_s=0.6, composed=True)
    assert run.returncode == 0
    assert run.metrics['samples'] == 600  # one state and one command per step
    commands = run.metrics['commands']  # the last one's effect comes after the run
    assert commands['applied'] + commands['unverified'] == 600
    # PD at the paper's gains sags under the head's weight by about G / Kp (docs/model.md:
    # about 0.1 m), and holds it there: the settled error stays within 0.15 m
    assert run.metrics['tip_error']['norm']['settled_max_m'] < 0.15

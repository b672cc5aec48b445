"""The one-process loop of a run's files: a part program's run, its feed override, and its
samples as the analysis reads them."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from engraver_ros.analysis.program import bag_program, sample_lines
from engraver_ros.core import ConfigError
from engraver_ros.core.parameter_files import RunFiles, resolve_run_files
from engraver_ros.nc.run import PROGRAM_SCENARIO, load_program_run, program_parameter_file
from engraver_ros.paths import config_file
from engraver_ros.simulation import run_data, run_loop

RATE_HZ = 1000.0
#: Feeds, a dwell and an arc, in the stock's top plane (mm, work origin on the head axis).
PROGRAM = """%
G17 G21 G90 G94 G64 P0.01
G0 X10 Y0
G1 X20 Y0 F3000
G4 P0.1
G3 X20 Y10 I0 J5
M2
%
"""


def program_files(tmp_path: Path, *content: str) -> RunFiles:
    """The files of ``engraver simulate --program`` of PROGRAM without the workpiece (it
    moves in the stock's top plane), then files of ``content``."""
    (tmp_path / 'p.ngc').write_text(PROGRAM)
    extra = []
    for i, text in enumerate(content):
        extra.append(tmp_path / f'extra_{i}.yaml')
        extra[-1].write_text(text)
    program = program_parameter_file(str(tmp_path / 'p.ngc'))
    try:
        return resolve_run_files([str(program), 'no_workpiece.yaml', *map(str, extra)],
                                 find=config_file,
                                 scenario=PROGRAM_SCENARIO, command='simulate')
    finally:
        program.unlink()


def feed(value: str) -> str:
    return f'/**:\n  ros__parameters:\n    feed_override: {value}\n'


def test_a_feed_override_plans_the_program_as_the_generator_takes_it(tmp_path: Path) -> None:
    """feed_override 0.5: the loop's reference is the program's plan with its feeds
    halved from the start (what the trajectory generator does with the parameter), bit
    for bit, and the run ends with that plan."""
    run = program_files(tmp_path, feed('0.5'))
    loop = run_loop(run, rate_hz=RATE_HZ)
    planned = load_program_run(run.scenario.trajectory, run.machine, RATE_HZ)
    plain_end_s = planned.end_s
    planned.path.set_feed_scale(0.0, 0.5)
    assert loop.duration_s == planned.end_s > plain_end_s
    expected = np.array([planned.path.sample(t).position for t in loop.result.time_s])
    np.testing.assert_array_equal(loop.result.tip_reference, expected)


@pytest.mark.parametrize(('value', 'program', 'reason'), [
    ('1', True, 'decimal number from 0.1 to 2.0'),
    ('2.5', True, 'decimal number from 0.1 to 2.0'),
    ('0.5', False, 'needs a program trajectory'),
])
def test_a_bad_feed_override_is_refused_before_the_run(tmp_path: Path, value: str,
                                                       program: bool, reason: str) -> None:
    if program:
        run = program_files(tmp_path, feed(value))
    else:
        (tmp_path / 'f.yaml').write_text(feed(value))
        run = resolve_run_files([str(tmp_path / 'f.yaml')], find=config_file,
                                command='simulate')
    with pytest.raises(ConfigError, match=reason):
        run_loop(run, rate_hz=RATE_HZ)


def test_a_program_run_s_samples_carry_what_its_bag_would(tmp_path: Path) -> None:
    """run_data of a program's run: the program as a bag's custom_data gives it (its text
    by its digest, read back as the run planned it), each sample's line as nc/status
    gives it, the machine the run had, no cutting force without a workpiece."""
    loop = run_loop(program_files(tmp_path), rate_hz=RATE_HZ)
    data = run_data(loop)
    custom = data.custom_data
    assert hashlib.sha256(custom['program_text'].encode()).hexdigest() == \
        custom['program_sha256'] == loop.program.program.sha256
    assert json.loads(custom['machine']) == json.loads(json.dumps(
        loop.machine.as_parameters(), default=list))
    again = bag_program(custom)
    assert again is not None and again.program.moves == loop.program.program.moves
    lines = sample_lines(data.status, data.time_s)
    assert lines.tolist() == [loop.program.status(t).line for t in data.time_s]
    assert set(lines.tolist()) == {3, 4, 5, 6, 7}  # the motions, the dwell, then M2
    assert data.cutting_force is None and 'workpiece' not in custom

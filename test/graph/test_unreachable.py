"""Programs the machine cannot follow: references outside the workspace, through bringup.

The inverse kinematics' policy decides (``unreachable``): reject ends the run (exit 3)
saying why, clamp goes on at the workspace's edge, counted; the bag is complete either way.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import isolated_env, unique_domain

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]

UNREACHABLE = """/**:
  ros__parameters:
    scenario:
      name: unreachable
      duration_s: 0.2
      trajectory:
        type: circle
        radius_m: 5.0
        period_s: 7.0
        center_m: [0.0, 0.0, -0.5]
      disturbance:
        type: none
"""


def test_unreachable_references_are_reported_and_reject_exits_3(tmp_path: Path) -> None:
    """A 5 m circle: every reference is outside the workspace. The two policies' runs go
    at once, each in its own domain, each with the six nodes in one process (--composed,
    a third of the CPU; the policy is the inverse kinematics' alone): reject exits 3,
    clamp 0, each says why, and both bags are complete."""
    scenario = tmp_path / 'unreachable.yaml'
    scenario.write_text(UNREACHABLE)
    procs = {}
    for policy in ('reject', 'clamp'):
        ik = tmp_path / f'ik_{policy}.yaml'
        ik.write_text(f'inverse_kinematics:\n  ros__parameters:\n    unreachable: {policy}\n')
        procs[policy] = subprocess.Popen(
            [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
             '--params-file', 'computed_torque.yaml', '--params-file', str(ik),
             '--output-dir', str(tmp_path), '--name', policy, '--quiet', '--timeout-s', '120',
             '--composed'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=isolated_env(unique_domain()), cwd=REPO)
    outs = {policy: proc.communicate(timeout=180) for policy, proc in procs.items()}
    for policy, code in (('reject', 3), ('clamp', 0)):
        stdout, stderr = outs[policy]
        assert procs[policy].returncode == code, stdout + stderr
        warnings = [line for line in stderr.splitlines() if 'WARNING' in line]
        assert any(f'{policy}ed_unreachable' in line for line in warnings), stderr
        if code:
            assert 'unreachable and rejected' in stderr.splitlines()[-1]
        assert (tmp_path / policy / 'metadata.yaml').is_file()  # the bag is complete either way

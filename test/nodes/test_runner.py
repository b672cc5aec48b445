"""The runner's bound on a node's teardown: a hung teardown ends the process, loudly."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

#: A process that runs ``body`` inside the runner's teardown bound, set to 1 s.
PROGRAM = textwrap.dedent("""
    import sys, time
    from engraver_ros.nodes import runner
    runner.TEARDOWN_BOUND_S = 1
    with runner._bounded_teardown(until_exit={until_exit}):
        {body}
    print('after the teardown', flush=True)
    {after}
""")


def run(body: str, until_exit: bool, after: str = '') -> subprocess.CompletedProcess[str]:
    code = PROGRAM.format(body=body, until_exit=until_exit, after=after)
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)


def test_a_hung_teardown_ends_the_process_with_its_stacks() -> None:
    """A teardown past the bound: the Python stacks on stderr, then SIGALRM ends it."""
    proc = run('time.sleep(30)', until_exit=False)
    assert proc.returncode == -signal.SIGALRM, proc
    assert 'Timeout (0:00:01)!' in proc.stderr, proc.stderr
    assert 'File "<string>", line 6 in <module>' in proc.stderr, proc.stderr  # the sleep
    assert 'after the teardown' not in proc.stdout


@pytest.mark.parametrize('until_exit', [False, True])
def test_a_quick_teardown_exits_normally(until_exit: bool) -> None:
    """Within the bound: nothing printed, exit 0 (the bound kept over the exit is never
    reached by a quick one)."""
    proc = run('pass', until_exit=until_exit)
    assert proc.returncode == 0, proc
    assert proc.stderr == ''
    assert proc.stdout == 'after the teardown\n'


def test_the_bound_is_lifted_after_the_block_unless_the_process_exits() -> None:
    """In-process (a test calling a node's main): after the block the process is not
    ended; a node process' bound also covers what runs after it (its exit)."""
    kept = run('pass', until_exit=False, after='time.sleep(3); print("still here")')
    assert kept.returncode == 0 and kept.stdout.endswith('still here\n'), kept
    exiting = run('pass', until_exit=True, after='time.sleep(30)')
    assert exiting.returncode == -signal.SIGALRM, exiting

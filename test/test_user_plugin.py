"""Users' own integration tests: the installed pytest plugin and bring-your-own-node runs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosutil import bag_messages, isolated_env, unique_domain

from engraver_ros.bag import read_summary
from engraver_ros.contract import read_joint_values

#: Every test here runs ROS 2 nodes (``-m "not graph"`` leaves them out).
pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / 'examples'


def user_pytest(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """pytest in ``folder`` (outside the repository) with only the installed package."""
    env = isolated_env(unique_domain())
    env.pop('PYTHONPATH', None)
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           '--basetemp', str(folder / 'tmp'), *args], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=400)


#: A user's controller as a process: the example's PD law, commanding the five joints by
#: name in another order (the gantry's efforts 0: head_only).
FIVE_JOINTS = """import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pd_feedforward_controller import PdFeedforwardController, main


class FiveJoints(PdFeedforwardController):
    COMMAND_JOINTS = ['rod_2', 'gantry_y', 'rod_3', 'gantry_x', 'rod_1']


if __name__ == '__main__':
    sys.exit(main(node_class=FiveJoints))
"""

#: A user's test file beside the example's: the same controller as a process with the
#: five joints (the package's other five nodes composed, in one process), one with a
#: gantry feed-forward (refused in head_only, and said why), and a realtime plant with the
#: user's node in the plugin's ros_context.
VARIANTS = """import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pd_feedforward_controller import PdFeedforwardController

from engraver_ros.testing import EngraverRunError

HERE = Path(__file__).resolve().parent


def test_five_joints_in_another_order_from_a_process(engraver_run):
    run = engraver_run(law='pd', replace=['controller'], duration_s=0.6, name='five',
                       nodes=[[sys.executable, str(HERE / 'five_joints.py')]], composed=True)
    assert run.metrics['samples'] == 600


class GantryFeedForward(PdFeedforwardController):
    COMMAND_JOINTS = ['gantry_x', 'gantry_y', 'rod_1', 'rod_2', 'rod_3']
    GANTRY_EFFORT_N = 5.0


def test_a_gantry_feed_forward_is_refused_and_the_error_says_why(engraver_run, tmp_path):
    short = tmp_path / 'short_liveness.yaml'
    short.write_text('plant_simulator:\\n  ros__parameters:\\n    liveness_timeout_s: 4.0\\n')
    with pytest.raises(EngraverRunError) as failed:
        engraver_run(law='pd', replace=['controller'], nodes=[GantryFeedForward],
                     duration_s=0.3, params_files=[short], name='refused')
    lines = str(failed.value).splitlines()
    assert lines[0] == ('the run failed (exit status 1): messages refused (the count and '
                        'the first of each kind):')
    assert lines[1].startswith('  plant_simulator: ')
    assert 'dropped_bad_command_clamped_gantry; the first: rod_forces/command from ' \\
           '/my_controller stamped 0.0000 s' in lines[1]
    assert 'the gantry is clamped' in lines[1]
    assert any('failed: no rod_forces/command' in line for line in lines[2:])


def test_a_realtime_plant_steps_with_my_node_in_ros_context(ros_context):
    from engraver_ros.core import ControllerConfig, RodReference, RodState, load_machine_params
    from engraver_ros.core import Kinematics
    from engraver_ros.nodes.plant_simulator import PlantSimulator
    from engraver_ros.paths import config_file

    machine = load_machine_params(config_file('machine.yaml'))
    plant = PlantSimulator(context=ros_context.context, parameter_overrides=[
        *(Parameter(f'machine.{k}', value=v) for k, v in machine.as_parameters().items()),
        Parameter('mode', value='realtime'), Parameter('rate_hz', value=200.0),
        Parameter('scenario.duration_s', value=0.5), Parameter('start_delay_s', value=0.0)])
    ros_context.add(plant)
    kin = Kinematics(machine)
    home = kin.rod_lengths(kin.home_pose())
    law = ControllerConfig(law='pd_gravity').make_law(machine)
    mine = ros_context.node('my_holder')
    pub = mine.create_publisher(JointState, 'rod_forces/command', 10)

    def hold_home(state):
        rods = [list(state.name).index(n) for n in ('rod_1', 'rod_2', 'rod_3')]
        forces = law.command(RodReference.of(home), RodState.of(
            [state.position[i] for i in rods], [state.velocity[i] for i in rods]))
        command = JointState(name=['rod_1', 'rod_2', 'rod_3'], effort=[float(f) for f in forces])
        command.header.stamp = state.header.stamp
        pub.publish(command)

    mine.create_subscription(JointState, 'joint_states', hold_home, 10)
    assert ros_context.spin_until(lambda: plant.finished, timeout_s=30.0)
    assert plant.plant.steps == 100
    # on the wall clock a loaded machine may answer a state late: the plant holds then
    assert plant.diagnostics.counters['late_commands'] < plant.plant.steps
    lengths, _ = plant.plant.joint_state_values()
    assert max(abs(a - b) for a, b in zip(lengths[2:], home)) < 0.01  # held near home
"""


class UserSuite:
    """What the user's folder ran: pytest's output, bringup's lines with their arrival
    times, and the folder (bags under tmp/)."""

    def __init__(self, folder: Path, returncode: int, stdout: str,
                 stderr: list[tuple[float, str]], builtin: Path) -> None:
        self.folder, self.returncode, self.stdout = folder, returncode, stdout
        self.stderr, self.builtin = stderr, builtin

    def bag(self, test: str, run: str) -> Path:
        return next((self.folder / 'tmp').glob(f'{test}*/{run}'))


@pytest.fixture(scope='module')
def user_suite(tmp_path_factory: pytest.TempPathFactory) -> UserSuite:
    """The example and the variants in a folder outside the repository, run by pytest with
    only the installed package (-s: bringup's lines as they come), beside the built-in pd
    controller's run of the same scenario (lockstep: the load changes nothing)."""
    import threading
    import time

    from engraver_ros.testing import _duration_file

    root = tmp_path_factory.mktemp('plugin')
    user = root / 'user'
    user.mkdir()
    for f in ('pd_feedforward_controller.py', 'test_pd_feedforward.py'):
        shutil.copy(EXAMPLES / f, user / f)
    (user / 'five_joints.py').write_text(FIVE_JOINTS, encoding='utf-8')
    (user / 'test_variants.py').write_text(VARIANTS, encoding='utf-8')
    scenario = _duration_file(None, None, 0.6, root)
    builtin = subprocess.Popen(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--scenario', str(scenario),
         '--law', 'pd', '--output-dir', str(root / 'builtin'), '--name', 'pd', '--quiet',
         '--composed'],  # the six nodes in one process: a third of the CPU, the same values
        env=isolated_env(unique_domain()), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    env = isolated_env(unique_domain())
    env.pop('PYTHONPATH', None)
    proc = subprocess.Popen([sys.executable, '-m', 'pytest', '-q', '-s', '-p',
                             'no:cacheprovider', '--basetemp', str(user / 'tmp')], cwd=user,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[tuple[float, str]] = []

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append((time.time(), line))

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    assert proc.stdout is not None
    stdout = proc.stdout.read()  # not communicate(): it would read stderr too
    proc.wait(timeout=600)
    reader.join(timeout=10)
    builtin_out, _ = builtin.communicate(timeout=300)
    assert builtin.returncode == 0, builtin_out
    return UserSuite(user, proc.returncode, stdout, lines, root / 'builtin' / 'pd')


def assert_same_run(mine: Path, theirs: Path) -> None:
    """Every state, command (the five joints by name) and tip of two bags, bit for bit.
    The commands as the plant received them: a user's 10-deep command writer may lose
    some for the lagging recorder on /rod_forces/command itself (docs/testing.md)."""
    for topic in ('/joint_states', '/rod_forces/received', '/tip/state'):
        a, b = bag_messages(mine, topic), bag_messages(theirs, topic)
        assert len(a) == len(b) == 600, topic
        for field in ('position', 'velocity', 'effort'):
            if hasattr(a[0], field) and len(getattr(a[0], field)):
                # the five joints by name (the user's commands name the rods only)
                np.testing.assert_array_equal(
                    [read_joint_values(m.name, getattr(m, field), topic, 'head_only')
                     for m in a],
                    [read_joint_values(m.name, getattr(m, field), topic, 'head_only')
                     for m in b], err_msg=f'{topic}.{field}')
        if topic == '/tip/state':
            def tip(msgs: list[Any]) -> list[tuple[float, float, float]]:
                return [(m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in msgs]

            np.testing.assert_array_equal(tip(a), tip(b))


def test_the_users_tests_pass_through_the_installed_plugin(user_suite: UserSuite) -> None:
    """The example, the five-joint process, the refused feed-forward and the realtime
    in-process node: all pass in the user's folder (no conftest)."""
    assert user_suite.returncode == 0, user_suite.stdout + ''.join(
        line for _, line in user_suite.stderr)
    assert '4 passed' in user_suite.stdout


def test_the_example_runs_a_users_controller_in_the_loop_bit_for_bit(
        user_suite: UserSuite) -> None:
    """The user's PD node (in-process, the rods by name, rclpy's default QoS): its bag
    equals the built-in pd controller's on every state, command and tip."""
    replaced = user_suite.bag('test_my_controller_tracks_', 'run_1')
    assert read_summary(replaced).custom_data['replaced'] == 'controller'
    assert read_summary(replaced).custom_data['law'] == 'replaced'
    assert_same_run(replaced, user_suite.builtin)


def test_five_joints_in_another_order_run_the_same_bit_for_bit(user_suite: UserSuite) -> None:
    """The same law as a process commanding the five joints in another order, the
    package's other nodes composed in one process beside it."""
    five = user_suite.bag('test_five_joints_in_another_', 'five')
    assert read_summary(five).custom_data['replaced'] == 'controller'
    logs = five.parent / '.logs' / 'five'
    assert sorted(p.name for p in logs.glob('*.log')) == ['composed.log', 'user_0.log']
    assert [list(m.name) for m in bag_messages(five, '/rod_forces/received')[:1]] == [
        ['rod_2', 'gantry_y', 'rod_3', 'gantry_x', 'rod_1']]
    assert_same_run(five, user_suite.builtin)


def test_a_refused_command_is_printed_by_bringup_while_the_run_goes_on(
        user_suite: UserSuite) -> None:
    """The gantry feed-forward's first refusal: bringup prints the reason once, after the
    plant's ERROR line and before the plant gives the run up (its liveness bound)."""
    import re

    log = next((user_suite.folder / 'tmp').glob(
        'test_a_gantry_feed_forward_*/.logs/refused/plant_simulator.log')).read_text()

    def logged(kind: str, text: str) -> float:
        line = next(line for line in log.splitlines()
                    if line.startswith(f'[{kind}]') and text in line)
        return float(re.match(r'\[\w+\] \[([0-9.]+)\]', line).group(1))  # type: ignore[union-attr]

    printed = [(t, line) for t, line in user_suite.stderr
               if 'refused: plant_simulator: rod_forces/command' in line
               and 'clamped_gantry' in line]
    assert len(printed) == 1, ''.join(line for _, line in user_suite.stderr)
    assert 'head_only: the gantry is clamped' in printed[0][1]
    assert logged('ERROR', 'refused rod_forces/command') <= printed[0][0] \
        < logged('ERROR', 'no rod_forces/command')


def test_a_failing_users_node_fails_the_run_with_the_log_tails(tmp_path: Path) -> None:
    """A user's node (a command line) that exits at once: the test fails with an error
    naming it, its exit status and the tail of its log, as pytest shows it."""
    (tmp_path / 'test_broken.py').write_text(
        'import sys\n\n'
        'def test_broken_node(engraver_run):\n'
        "    engraver_run(replace=['controller'], duration_s=0.2, nodes=[[sys.executable, "
        "'-c', 'import sys; print(\"my controller cannot start\"); sys.exit(4)']])\n",
        encoding='utf-8')
    out = user_pytest(tmp_path)
    assert out.returncode == 1, out.stdout + out.stderr
    assert 'EngraverRunError' in out.stdout
    assert 'user_0 exited with code 4' in out.stdout
    assert 'my controller cannot start' in out.stdout
    assert '--- user_0.log' in out.stdout and '--- plant_simulator.log' in out.stdout

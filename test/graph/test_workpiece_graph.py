"""The workpiece cut in a run: the graph and the one-process loop bit for bit, the law's
force along the groove, the alarms ending the run, and the strict section."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosutil import bag_messages, isolated_env, unique_domain

from engraver_ros.core import ConfigError, load_controller_config, load_machine_params, simulate
from engraver_ros.core.cutter import CutAlarm
from engraver_ros.core.cutting import feed_per_tooth_m, mean_slot_force
from engraver_ros.core.scenario import load_scenario
from engraver_ros.core.workpiece import WorkpieceSpec
from engraver_ros.nc.run import cut_run, load_program_run
from engraver_ros.paths import config_file

REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 1000.0
MM = 1e-3

#: A 10 mm groove along X, 0.3 mm deep, with tool 1 (the 90-degree V-bit) at 18,000 rpm.
GROOVE = """%
(a 10 mm groove, 0.3 mm deep, with the 90-degree V-bit)
G17 G21 G90 G94 G64 P0.01
T1 M6
S18000 M3
G0 X-5 Y5 Z1
G1 Z-0.3 F300
G1 X5 F1200
G0 Z1
M2
%
"""
#: The same with the spindle stopped before the plunge (line 5).
STOPPED = GROOVE.replace('S18000 M3', 'S18000 M5')

WORKPIECE = """/**:
  ros__parameters:
    scenario:
      workpiece:
        material: mdf
        stock_size_m: [0.05, 0.05, 0.01]
"""
SPEC = WorkpieceSpec.from_mapping({'material': 'mdf', 'stock_size_m': [0.05, 0.05, 0.01]})


def bringup(folder: Path, program: str, name: str, *extra: str
            ) -> subprocess.CompletedProcess[str]:
    """``program`` through the six nodes in one process (``--composed``: its bag holds
    the six processes' messages, test_faults; a third of the CPU), cutting SPEC's stock."""
    (folder / f'{name}.ngc').write_text(program)
    (folder / 'workpiece.yaml').write_text(WORKPIECE)
    return subprocess.run(
        [sys.executable, '-m', 'engraver_ros.cli', 'bringup', '--program',
         str(folder / f'{name}.ngc'), '--params-file', 'computed_torque.yaml', '--params-file',
         str(folder / 'workpiece.yaml'), '--output-dir', str(folder), '--name', name,
         '--quiet', '--timeout-s', '240', '--composed', *extra],
        capture_output=True, text=True, env=isolated_env(unique_domain()), cwd=REPO, timeout=300)


def core_loop(program: Path) -> tuple[Any, Any]:
    """The one-process loop of ``program`` with the workpiece: its result and its cut."""
    machine = load_machine_params(config_file('machine.yaml'))
    law = load_controller_config(config_file('computed_torque.yaml')).make_law(machine)
    run = load_program_run({'type': 'program', 'file': str(program)}, machine, RATE_HZ)
    cut = cut_run(SPEC, run, machine, RATE_HZ)
    steps = round(run.end_s * RATE_HZ)
    return simulate(machine, law, run.path, steps / RATE_HZ, rate_hz=RATE_HZ, cut=cut), cut


@pytest.fixture(scope='module')
def groove_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp('workpiece')
    done = bringup(folder, GROOVE, 'groove')
    assert done.returncode == 0, done.stderr
    core, cut = core_loop(folder / 'groove.ngc')
    return {'bag': folder / 'groove', 'core': core, 'cut': cut, 'folder': folder}


def wrenches(bag: Path, topic: str) -> np.ndarray:
    return np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                     for m in bag_messages(bag, topic)])


@pytest.mark.graph
def test_the_graph_cuts_as_the_core_loop_bit_for_bit(groove_run: dict[str, Any]) -> None:
    bag, core = groove_run['bag'], groove_run['core']
    states = bag_messages(bag, '/joint_states')
    assert len(states) == len(core.time_s)
    np.testing.assert_array_equal(np.array([m.position for m in states])[:, 2:],
                                  core.rod_lengths)
    # no scenario disturbance: the applied force is the cut's alone, on its own topic too
    np.testing.assert_array_equal(wrenches(bag, '/disturbance/applied'), core.tip_force)
    np.testing.assert_array_equal(wrenches(bag, '/cutting/force'), core.tip_force)
    assert np.abs(core.tip_force).max() > 0.0


@pytest.mark.graph
def test_the_loop_s_contour_and_engraving_figures_equal_the_bag_s(
        groove_run: dict[str, Any]) -> None:
    """The one-process loop of the same files, analysed from its own samples (what a
    sweep's point does): its contour and engraving figures, per program line too, equal
    those `engraver analyze` takes from the graph's bag."""
    loop, bag = loop_and_bag_figures(groove_run['folder'], 'groove')
    assert bag['contour']['max_m'] > 0.0 and bag['engraving']['removed_m3'] > 0.0
    for key in ('contour', 'engraving', 'tip_error', 'rod_forces', 'end_s', 'samples'):
        assert loop[key] == bag[key], key


@pytest.mark.graph
def test_a_sweep_point_of_the_groove_s_files_equals_its_graph_run(
        groove_run: dict[str, Any]) -> None:
    """A program sweep's point (base: the groove and the workpiece) against the graph's
    bag of the same files, as ``engraver sweep --graph`` checks it: every signal, the
    cutting force among them, bit for bit; a point that cuts 1 % deeper differs first
    where the tool enters the stock."""
    from engraver_ros.sweeps.graph import compare_with_loop
    from engraver_ros.sweeps.points import check_points, expand
    from engraver_ros.sweeps.spec import load_spec

    folder = groove_run['folder']
    spec_path = folder / 'groove_sweep.yaml'
    spec_path.write_text(f"""base:
  program: {folder / 'groove.ngc'}
  params_files: [computed_torque.yaml, {folder / 'workpiece.yaml'}]
grid:
  scenario.workpiece.stock_top_m: [0.0, 0.00003]
metrics: [contour_max_m, depth_rms_m, cutting_force_peak_n]
""")
    spec = load_spec(spec_path)
    (same, same_run), (deeper, deeper_run) = check_points(spec, expand(spec, 1),
                                                          folder / 'sweep_points')
    check = compare_with_loop(spec, same, same_run, groove_run['bag'])
    assert check.equal, check.differences
    other = compare_with_loop(spec, deeper, deeper_run, groove_run['bag'])
    assert not other.equal and other.differences[0].startswith('tip: first differs at')


def loop_and_bag_figures(folder: Path, name: str, kinematics: str | None = None
                         ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The analysis of the one-process loop of :func:`bringup`'s files for ``name``, from
    the loop's samples, and `engraver analyze`'s of its bag."""
    from engraver_ros.analysis.metrics import analyze_run
    from engraver_ros.analysis.series import load_run
    from engraver_ros.core.parameter_files import resolve_run_files
    from engraver_ros.nc.run import PROGRAM_SCENARIO, program_parameter_file
    from engraver_ros.simulation import run_data, run_loop

    program = program_parameter_file(str(folder / f'{name}.ngc'))
    try:
        run = resolve_run_files([str(program), 'computed_torque.yaml',
                                 str(folder / 'workpiece.yaml')], find=config_file,
                                scenario=PROGRAM_SCENARIO, command='simulate')
    finally:
        program.unlink()
    loop = run_data(run_loop(run, rate_hz=RATE_HZ, kinematics=kinematics))
    return analyze_run(loop), analyze_run(load_run(folder / name))


@pytest.mark.graph
def test_the_groove_pushes_back_with_the_law_s_force(groove_run: dict[str, Any]) -> None:
    """Along the groove (tip below the top, moving at the programmed 20 mm/s): the force
    against the motion (-x), to its left (+y, M3) and up is the law's for the groove's
    0.3 mm at 18,000 rpm with 2 flutes, within 2 % (the tip tracks to a few um)."""
    core, cut = groove_run['core'], groove_run['cut']
    top = cut.cutter.zmap.stock.top_z_m
    speed = np.r_[0.0, np.linalg.norm(np.diff(core.tip, axis=0), axis=1) * RATE_HZ]
    steady = (core.tip[:, 2] < top - 0.29 * MM) & (np.abs(speed - 0.02) < 1e-4)
    steady[1:] &= steady[:-1]  # the force of step k is the cut of the step before
    assert steady.sum() > 300
    f_z = feed_per_tooth_m(0.02, 18000 * math.pi / 30, 2)
    law = mean_slot_force(SPEC.material, 0.3 * MM, f_z, 2, math.radians(45.0))
    force = core.tip_force[steady].mean(axis=0)
    assert force == pytest.approx([-law.against_feed_n, law.across_feed_n, law.axial_n],
                                  rel=0.02)
    removed = cut.cutter.zmap.removed_volume_m3()
    ends = math.pi * ((0.1 * MM + 0.3 * MM) ** 3 - (0.1 * MM) ** 3) / 3.0
    assert removed == pytest.approx(10 * MM * (0.2 * MM * 0.3 * MM + (0.3 * MM) ** 2) + ends,
                                    rel=0.03)


@pytest.mark.graph
def test_the_offline_surface_is_the_plant_s_and_analyze_measures_it(
        groove_run: dict[str, Any]) -> None:
    """``engraver analyze`` rebuilds the surface from the bag alone, equal bit for bit to
    the one the core loop cut (which the graph equals); followed to a few um, the groove
    is the intended one to about that, and its width is the V-bit's 0.2 + 2 x 0.3 mm."""
    from engraver_ros.analysis import analyze_bag
    from engraver_ros.analysis.engraving import run_engraving
    from engraver_ros.analysis.series import load_run

    bag, cut = groove_run['bag'], groove_run['cut']
    engraving = run_engraving(load_run(bag))
    assert engraving is not None
    plant = cut.cutter.zmap
    assert set(engraving.actual.tiles) == set(plant.tiles)
    for key, block in plant.tiles.items():
        np.testing.assert_array_equal(engraving.actual.tiles[key], block)
    result = analyze_bag(bag, out_dir=bag.parent / 'analysis')
    e = result.metrics['engraving']
    assert e['material'] == 'mdf'
    assert e['removed_m3'] == plant.removed_volume_m3()
    assert e['gouge_max_m'] < 0.02 * MM and e['excess_max_m'] < 0.02 * MM
    assert e['stations'] > 10
    assert e['intended_width_mean_m'] == pytest.approx(0.8 * MM, abs=0.01 * MM)
    assert abs(e['width_error_max_m']) < 0.02 * MM and abs(e['width_error_min_m']) < 0.02 * MM
    force = np.linalg.norm(groove_run['core'].tip_force, axis=1)
    assert e['peak_force_n'] == pytest.approx(float(force.max()), rel=1e-12)
    groove_line = e['per_line']['8']  # G1 X5 F1200
    assert groove_line['text'].startswith('G1 X5')
    assert groove_line['stations'] == e['stations']
    assert groove_line['removed_m3'] > 0.9 * e['removed_m3']
    names = {p.name for p in result.files}
    assert {'engraving.png', 'engraving_deviation.png'} <= names


@pytest.mark.graph
def test_the_stl_of_the_bag_is_the_plant_s_surface_closed(groove_run: dict[str, Any],
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    """From tip/state and nc/status alone, the surface is the plant's bit for bit; the STL
    of every cell holds the stock less the removed volume."""
    import trimesh

    from engraver_ros.analysis.engraving import bag_surface
    from engraver_ros.cli import main

    bag, plant = groove_run['bag'], groove_run['cut'].cutter.zmap
    rebuilt = bag_surface(bag)
    assert rebuilt is not None
    assert set(rebuilt[0].tiles) == set(plant.tiles)
    for key, block in plant.tiles.items():
        np.testing.assert_array_equal(rebuilt[0].tiles[key], block)
    stl = bag.parent / 'groove.stl'
    assert main(['workpiece', str(bag), '--stl', str(stl), '--step', '1']) == 0
    assert 'every cell' in capsys.readouterr().out
    mesh = trimesh.load_mesh(stl)
    assert mesh.is_watertight
    stock = plant.stock.size_m[0] * plant.stock.size_m[1] * plant.stock.size_m[2]
    # float32 coordinates in the file, the top face at world z = -0.5 m: to 1e-5 of the block
    assert mesh.volume == pytest.approx(stock - plant.removed_volume_m3(), rel=1e-5)


@pytest.mark.graph
def test_the_surface_grows_on_its_markers_to_the_plant_s_last_one(
        groove_run: dict[str, Any]) -> None:
    """workpiece/markers: the stock block first, then every 0.5 s of sim time the tiles cut
    since; each tile's last marker is the plant's final tile, its cut blocks at their
    lowest height, and every tile the cut lowered has one."""
    from rosbags.highlevel import AnyReader

    from engraver_ros.core.workpiece import pool_cells
    from engraver_ros.viz.surface import surface_step

    bag, plant = groove_run['bag'], groove_run['cut'].cutter.zmap
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/workpiece/markers']
        arrays = [reader.deserialize(raw, c.msgtype)
                  for c, _, raw in reader.messages(connections=connections)]
    assert len(arrays) >= 2
    stock = arrays[0].markers[0]
    assert (stock.ns, stock.type) == ('workpiece', 1)  # CUBE
    assert (stock.scale.x, stock.scale.y, stock.scale.z) == plant.stock.size_m
    stamps = [m.markers[-1].header.stamp.sec * 10 ** 9 + m.markers[-1].header.stamp.nanosec
              for m in arrays]
    assert stamps == sorted(stamps)
    assert all(t % 500_000_000 == 0 for t in stamps[:-1])  # the last: the run's end
    last = {m.id: m for a in arrays for m in a.markers if m.ns == 'workpiece_cut'}
    step, tiles_y = surface_step(plant), -(-plant.shape[1] // plant.tile)
    cut = {k for k, block in plant.tiles.items() if (block < plant.stock.top_z_m).any()}
    assert set(last) == {i * tiles_y + j for i, j in cut}
    for i, j in cut:
        heights = pool_cells(plant.tiles[(i, j)], step, lowest=True)
        expected = np.sort(np.repeat(heights[heights < plant.stock.top_z_m], 6))
        np.testing.assert_array_equal(np.sort([p.z for p in last[i * tiles_y + j].points]),
                                      expected)


@pytest.mark.graph
def test_the_animation_draws_the_engraving_as_it_grows(groove_run: dict[str, Any],
                                                       tmp_path: Path) -> None:
    from engraver_ros.analysis.animate import animate_bag, load_motion

    bag, plant = groove_run['bag'], groove_run['cut'].cutter.zmap
    motion = load_motion(bag)
    assert motion.surface and [p.time_s for p in motion.surface] == sorted(
        p.time_s for p in motion.surface)
    deepest = max(float(p.depth.max()) for p in motion.surface)
    top = plant.stock.top_z_m
    assert deepest == pytest.approx(top - min(float(b.min()) for b in plant.tiles.values()),
                                    abs=1e-12)
    out = animate_bag(bag, tmp_path / 'groove.gif', max_frames=4, log=lambda _: None)
    assert out.stat().st_size > 0


@pytest.mark.graph
def test_cutting_with_the_spindle_stopped_ends_the_run_with_the_line(tmp_path: Path) -> None:
    (tmp_path / 'stopped.ngc').write_text(STOPPED)
    with pytest.raises(CutAlarm, match=r'alarm at t = [0-9.]+ s, program line 7: cutting '
                                       r'with the spindle stopped'):
        core_loop(tmp_path / 'stopped.ngc')
    done = bringup(tmp_path, STOPPED, 'stopped')
    assert done.returncode == 1, done.stderr
    assert 'program line 7: cutting with the spindle stopped' in done.stderr, done.stderr


#: A 4 mm groove with the V-bit tilted 20 degrees about X (A20), across the groove.
TILTED = GROOVE.replace('G0 X-5 Y5 Z1\n', 'G0 X-2 Y5 Z1\nG0 A20\n').replace(
    'G1 X5 F1200', 'G1 X2 F1200').replace('a 10 mm groove', 'a 4 mm groove, tilted')


@pytest.mark.graph
def test_a_tilted_tool_cuts_through_the_graph_as_in_the_core_loop(tmp_path: Path) -> None:
    """tcp, the V-bit tilted 20 degrees across its groove: the graph and the one-process
    loop cut alike bit for bit (states, forces, the surface rebuilt from the bag); the
    section is the cone's projection (flanks at 45 + 20 and 45 - 20 degrees, within
    0.02 mm), and the engraving bringup reports matches the intended one, cut along the
    programmed tilt."""
    from engraver_ros.analysis.engraving import bag_surface
    from engraver_ros.core.machine_simulate import simulate_machine

    done = bringup(tmp_path, TILTED, 'tilted', '--kinematics', 'tcp', '--json')
    assert done.returncode == 0, done.stderr
    machine = dataclasses.replace(load_machine_params(config_file('machine.yaml')),
                                  kinematics='tcp')
    law = load_controller_config(config_file('computed_torque.yaml')).make_machine_law(machine)
    run = load_program_run({'type': 'program', 'file': str(tmp_path / 'tilted.ngc')},
                           machine, RATE_HZ, mode='tcp')
    cut = cut_run(SPEC, run, machine, RATE_HZ)
    steps = round(run.end_s * RATE_HZ)
    core = simulate_machine(machine, law, run.path.tool_sample, steps / RATE_HZ,
                            rate_hz=RATE_HZ, mode='tcp', cut=cut)
    bag = tmp_path / 'tilted'
    np.testing.assert_array_equal([m.position for m in bag_messages(bag, '/joint_states')],
                                  core.joints)
    plant = cut.cutter.zmap
    rebuilt = bag_surface(bag)
    assert rebuilt is not None and set(rebuilt[0].tiles) == set(plant.tiles)
    for key, block in plant.tiles.items():
        np.testing.assert_array_equal(rebuilt[0].tiles[key], block)
    # the section at X0, program Y5: the flanks from the tilted flat's ends
    top, tau, half, f = plant.stock.top_z_m, math.radians(20), math.radians(45), 0.1 * MM
    x0, y0 = 0.0, 5 * MM
    i = int((x0 - plant.stock.min_xy_m[0]) / plant.cell_m)
    h = plant.heights(i, i + 1, 0, plant.shape[1])[0]
    _, y = plant.centre(np.full(plant.shape[1], i), np.arange(plant.shape[1]))
    cut = np.flatnonzero(h < top)
    edges = []  # each flank's line through its two outermost cut cells, to the top face
    for outer, inner in ((cut[0], cut[0] + 1), (cut[-1], cut[-1] - 1)):
        slope = (h[outer] - h[inner]) / (y[outer] - y[inner])
        edges.append(y[outer] + (top - h[outer]) / slope - y0)
    left = -f * math.cos(tau) - (0.3 * MM + f * math.sin(tau)) * math.tan(half + tau)
    right = f * math.cos(tau) + (0.3 * MM - f * math.sin(tau)) * math.tan(half - tau)
    assert edges[0] == pytest.approx(left, abs=0.01 * MM)
    assert edges[1] == pytest.approx(right, abs=0.01 * MM)
    e = json.loads(done.stdout[done.stdout.index('{'):])['engraving']  # bringup's summary
    assert e['gouge_max_m'] < 0.02 * MM and e['excess_max_m'] < 0.03 * MM
    assert e['removed_m3'] == pytest.approx(e['intended_removed_m3'], rel=0.02)
    # the loop's own samples give the analysis the bag gives (the cut along its tilts)
    loop, analysed = loop_and_bag_figures(tmp_path, 'tilted', kinematics='tcp')
    for key in ('contour', 'engraving', 'gantry_forces', 'tip_error'):
        assert loop[key] == analysed[key], key
    # the bag's tilts are read back from tip/state's quaternion: equal to round-off
    assert loop['tool_axis'] == pytest.approx(analysed['tool_axis'], rel=1e-9, abs=1e-15)


def test_a_workpiece_section_is_strict(tmp_path: Path) -> None:
    """A workpiece needs a program; its material must be known (file and key named)."""
    section = '      workpiece:\n        material: {}\n'
    circle = tmp_path / 'circle.yaml'
    circle.write_text(config_file('paper_simulation.yaml').read_text() + section.format('mdf'))
    with pytest.raises(ConfigError, match=r'circle.yaml: scenario.workpiece needs a part '
                                          r'program'):
        load_scenario(circle)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(config_file('program.yaml').read_text() + section.format('oak'))
    with pytest.raises(ConfigError, match=r"bad.yaml: scenario.workpiece.material: unknown "
                                          r"material 'oak'"):
        load_scenario(bad)
    good = tmp_path / 'good.yaml'
    good.write_text(config_file('program.yaml').read_text() + section.format('pmma'))
    assert load_scenario(good).workpiece_spec == WorkpieceSpec.from_mapping({'material': 'pmma'})

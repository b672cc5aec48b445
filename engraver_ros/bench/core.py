"""Benchmark of the numerical core: forward dynamics, plant steps, laws, IK, NC planning,
the cut (one process, one core)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from ..core import (
    LAW_NAMES,
    Circle,
    ControllerConfig,
    Kinematics,
    MachineParams,
    Plant,
    RodReference,
    RodState,
)

__all__ = ['cut_figures', 'planning_figures', 'print_benchmark', 'program_cut_figures',
           'run_benchmark']


def _best_us(fn: Callable[[], object], calls: int, repeats: int = 5) -> float:
    """Best of ``repeats`` timings of ``calls`` calls, in microseconds per call."""
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def planning_figures(repeats: int = 3, samples: int = 5000) -> dict[str, float]:
    """The NC planner on long_program() (10,000+ lines): planning throughput in moves
    (the interpreter's canonical moves, one per motion block) per second, the median of
    ``repeats`` plans with their range, and the cost of one PlannedPath.sample at the
    control rate (successive 1 ms steps, as the trajectory generator asks; best of 5)."""
    import statistics

    from ..nc.config import InterpreterConfig
    from ..nc.engrave import long_program
    from ..nc.interpreter import parse_program
    from ..nc.planner import plan_program
    from ..nc.run import DEFAULT_WORK_OFFSET_M

    params = MachineParams()
    kin = Kinematics(params)
    start = tuple(float(x) for x in kin.pose_to_tip(kin.home_pose()))
    config = InterpreterConfig(start_m=start, work_offset_m=DEFAULT_WORK_OFFSET_M,  # type: ignore[arg-type]
                               tool_offsets_m=params.tool_length_offsets_m,
                               tool_numbers=params.tool_numbers,
                               tolerance_m=params.path_tolerance_m)
    text = long_program()
    program = parse_program(text, config, 'long_program.ngc')
    blocks = len(program.moves)
    rates, whole = [], []
    path = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        path = plan_program(program, params)
        rates.append(blocks / (time.perf_counter() - t0))
        t0 = time.perf_counter()  # the text to a plan: the interpreter too
        plan_program(parse_program(text, config, 'long_program.ngc'), params)
        whole.append(blocks / (time.perf_counter() - t0))
    assert path is not None
    first = 0.5 * path.duration_s
    best = float('inf')
    for r in range(5):
        times = [first + (r * samples + k) * 1e-3 for k in range(samples)]
        t0 = time.perf_counter()
        for t in times:
            path.sample(t)
        best = min(best, (time.perf_counter() - t0) / samples)
    return {'planning_moves': float(blocks),
            'planning_blocks_per_s': statistics.median(rates),
            'planning_blocks_per_s_min': min(rates),
            'planning_blocks_per_s_max': max(rates),
            'interpret_and_plan_blocks_per_s': statistics.median(whole),
            'plan_sample_us': best * 1e6}


def cut_figures(steps: int = 500, repeats: int = 3) -> dict[str, float]:
    """One plant step of the cut (core.cutter): a 0.3 mm deep groove of the default 90-degree
    V-bit at 20 mm/s and 1 kHz in MDF, 0.02 mm cells; the median step time [us] of
    ``repeats`` grooves of ``steps`` steps each, with the slowest and fastest medians."""
    from ..core.cutter import Cutter, Spindle
    from ..core.material import material
    from ..core.workpiece import Stock, ZMap

    tool = MachineParams().tool_table[1]
    stock = Stock(min_xy_m=(0.0, 0.0), size_m=(0.02, 0.02, 0.005), top_z_m=0.0)
    spindle = Spindle(1, 18000.0 * math.pi / 30.0, 'cw')
    medians = []
    for _ in range(repeats):
        cutter = Cutter(ZMap(stock, 2e-5), material('mdf'), {1: tool})
        times = []
        for k in range(steps):
            a, b = (0.005 + k * 2e-5, 0.01, -3e-4), (0.005 + (k + 1) * 2e-5, 0.01, -3e-4)
            t0 = time.perf_counter()
            cutter.step(a, b, 1e-3, spindle)
            times.append(time.perf_counter() - t0)
        medians.append(float(np.median(times)) * 1e6)
    return {'cut_step_us': float(np.median(medians)), 'cut_step_us_min': min(medians),
            'cut_step_us_max': max(medians)}


def program_cut_figures(program: str = 'engraving_text.ngc') -> dict[str, float]:
    """The cut over a whole shipped program (default stock, MDF): its planned tip path
    at 1 kHz through a fresh cut, step by step as the plant takes it; the mean time per
    step [us] (most steps are in air) and the steps."""
    from ..core.workpiece import WorkpieceSpec
    from ..nc.run import cut_run, load_program_run

    machine = MachineParams()
    run = load_program_run({'type': 'program', 'file': program}, machine, 1000.0)
    cut = cut_run(WorkpieceSpec.from_mapping({'material': 'mdf'}), run, machine, 1000.0)
    steps = round(run.path.duration_s * 1000.0)
    tips = [tuple(float(v) for v in run.path.sample(k / 1000.0).position) for k in range(steps)]
    t0 = time.perf_counter()
    for k, tip in enumerate(tips):
        cut.force(k, tip)  # type: ignore[arg-type]
    mean_us = (time.perf_counter() - t0) / steps * 1e6
    return {'program_cut_us': mean_us, 'program_cut_steps': float(steps)}


def run_benchmark(quick: bool = False) -> dict[str, float]:
    """Time the core's hot paths and return the figures (microseconds, steps/s)."""
    params = MachineParams()
    n = 500 if quick else 5000
    kin = Kinematics(params)
    pose = (0.05, -0.08, 0.37)
    rate = (0.2, -0.1, 0.05)
    kernel = kin.kernel
    lengths = kin.rod_lengths(pose)
    g_rod = np.linalg.solve(kin.rod_jacobian(pose).T, np.array(kernel.terms(*pose, 0, 0, 0)[2]))
    forces = (float(g_rod[0]), float(g_rod[1]), float(g_rod[2]))
    zero = (0.0, 0.0, 0.0)
    figures: dict[str, float] = {}
    figures['forward_dynamics_us'] = _best_us(lambda: kernel.accel(pose, rate, forces, zero),
                                              n * 4)
    plant = Plant(params, 1.0e-3, pose=pose, pose_rate=rate)

    def plant_step() -> None:
        plant.step(forces)
        if plant.steps % 500 == 0:
            plant.reset(pose, rate)

    figures['plant_step_us'] = _best_us(plant_step, n * 2)
    figures['plant_steps_per_s'] = 1.0e6 / figures['plant_step_us']
    # the whole 5-DOF machine (gantry + head): one RK4 step of the coupled model
    from ..core.gantry_dynamics import GantryPlant

    state5 = (0.0, 0.0, *pose)
    rate5 = (0.05, -0.02, *rate)
    machine = GantryPlant(params, 1.0e-3, state=state5, rate=rate5)

    def machine_step() -> None:
        machine.step((0.0, 0.0), forces)
        if machine.steps % 500 == 0:
            machine.reset(state5, rate5)

    figures['machine_plant_step_us'] = _best_us(machine_step, n * 2)
    figures['machine_plant_steps_per_s'] = 1.0e6 / figures['machine_plant_step_us']
    circle = Circle()
    sample = circle.sample(1.0)
    figures['inverse_kinematics_us'] = _best_us(
        lambda: kin.rod_motion_from_tip(sample.position, sample.velocity, sample.acceleration),
        n)
    ref = RodReference.of(lengths + 0.001, np.full(3, 0.01), np.zeros(3))
    state = RodState.of(lengths, np.array([0.01, -0.02, 0.0]))
    config = ControllerConfig()
    for name in LAW_NAMES:
        figures[f'law_{name}_us'] = _best_us(partial(config.make_law(params, name).command,
                                                     ref, state), n)
    figures.update(planning_figures(samples=1000 if quick else 5000))
    figures.update(cut_figures(steps=100 if quick else 500))
    if not quick:
        figures.update(program_cut_figures())
        figures['program_plant_steps_per_s'] = 1.0e6 / (figures['plant_step_us']
                                                        + figures['program_cut_us'])
    return figures


def print_benchmark(figures: dict[str, float]) -> None:
    """Print the figures as a table."""
    labels = {
        'forward_dynamics_us': 'forward dynamics (M, c, G, solve) [us/eval]',
        'plant_step_us': 'plant step, RK4, dt = 1 ms [us/step]',
        'plant_steps_per_s': 'plant steps per second, one core [1/s]',
        'machine_plant_step_us': '5-DOF plant step (gantry + head), RK4 [us/step]',
        'machine_plant_steps_per_s': '5-DOF plant steps per second, one core [1/s]',
        'inverse_kinematics_us': 'tip reference -> rod reference (IK) [us]',
        'planning_moves': 'NC planning: long_program() moves [-]',
        'planning_blocks_per_s': 'NC planning throughput, median of 3 [blocks/s]',
        'planning_blocks_per_s_min': 'NC planning throughput, slowest of 3 [blocks/s]',
        'planning_blocks_per_s_max': 'NC planning throughput, fastest of 3 [blocks/s]',
        'interpret_and_plan_blocks_per_s': 'NC interpret + plan, median of 3 [blocks/s]',
        'plan_sample_us': 'planned program sample(t), 1 kHz steps [us]',
        'cut_step_us': 'cut + force, V-bit groove, median of 3 [us/step]',
        'cut_step_us_min': 'cut + force, fastest of the 3 medians [us/step]',
        'cut_step_us_max': 'cut + force, slowest of the 3 medians [us/step]',
        'program_cut_us': 'cut of engraving_text.ngc, mean of its steps [us/step]',
        'program_cut_steps': 'engraving_text.ngc: planned steps at 1 kHz [-]',
        'program_plant_steps_per_s': 'plant step + cut on engraving_text.ngc [1/s]',
    }
    for key, value in figures.items():
        label = labels.get(key, f'law {key[4:-3]} command [us]' if key.startswith('law_') else key)
        print(f'{label:<48} {value:12.1f}')
    target = 10000.0
    verdict = 'meets' if figures['plant_steps_per_s'] >= target else 'MISSES'
    print(f'target: >= {target:.0f} plant steps/s (10x real time at 1 kHz): {verdict}')
    if 'machine_plant_steps_per_s' in figures:
        verdict = 'meets' if figures['machine_plant_steps_per_s'] >= target else 'MISSES'
        print(f'target: >= {target:.0f} 5-DOF plant steps/s: {verdict}')
    if 'planning_blocks_per_s' in figures:
        plan_target = 20000.0
        verdict = 'meets' if figures['planning_blocks_per_s'] >= plan_target else 'MISSES'
        print(f'target: >= {plan_target:.0f} planned blocks/s (median): {verdict}')
        whole = 'meets' if figures['interpret_and_plan_blocks_per_s'] >= plan_target \
            else 'MISSES'
        print(f'         with the interpreter too: {whole}')
    if 'cut_step_us' in figures:
        cut_target = 30.0
        verdict = 'meets' if figures['cut_step_us'] <= cut_target else 'MISSES'
        print(f'target: <= {cut_target:.0f} us per cut step (median): {verdict}')
    if 'program_plant_steps_per_s' in figures:
        verdict = 'meets' if figures['program_plant_steps_per_s'] >= target else 'MISSES'
        print(f'target: >= {target:.0f} plant steps/s with the cut of engraving_text.ngc: '
              f'{verdict}')

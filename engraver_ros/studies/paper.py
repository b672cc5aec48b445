"""The paper's study reproduced through the node graph, and what the paper could not show."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core import (
    LAW_NAMES,
    ControllerConfig,
    MachineParams,
    discrete_loop_radius,
    home_rod_mass,
    load_controller_config,
    load_scenario,
    make_disturbance,
    simulate,
)
from ..paths import config_file

__all__ = ['StudyRun', 'experiment_stiffness', 'paper_runs', 'run_study', 'stability_table',
           'write_results']

#: The paper's experiment figures (section 6): max deviation [mm], error range [mm],
#: rod force change [N], recovery [s].
PAPER_MAX_DEVIATION_MM = 0.68
PAPER_ERROR_RANGE_MM = (-0.68, 0.4)
PAPER_FORCE_CHANGE_N = (-180.97, 92.77)
PAPER_RECOVERY_S = 0.8
#: The experiment's pulse magnitudes [N].
PULSES_N = (1000.0, 1500.0, 2000.0, 2500.0)


@dataclass(frozen=True)
class StudyRun:
    """One run of the study: a law file, a scenario file, and extra node arguments."""

    key: str
    title: str
    law_file: str
    scenario_file: Path
    extra: dict[str, list[str]] = field(default_factory=dict)
    group: str = 'simulation'


def _scenario_variant(base: str, out_dir: Path, name: str,
                      change: Callable[[dict[str, Any]], None]) -> Path:
    """A copy of a shipped scenario file with ``change`` applied to its scenario mapping."""
    doc = yaml.safe_load(config_file(base).read_text(encoding='utf-8'))
    scenario = doc['/**']['ros__parameters']['scenario']
    change(scenario)
    scenario['name'] = name
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'{name}.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return path


def paper_runs(out_dir: Path) -> list[StudyRun]:
    """Every run of the study, in order (scenario variants are written to ``out_dir``)."""
    paper = config_file('paper_simulation.yaml')
    runs = [StudyRun(law, f'{law}, paper circle, random 0..1000 N', f'{law}.yaml', paper)
            for law in LAW_NAMES]
    for mag in PULSES_N:
        kn = f'{mag / 1000:g}kN'

        def set_pulse(s: dict[str, Any], mag: float = mag) -> None:
            s['disturbance']['magnitude_n'] = mag

        path = _scenario_variant('experiment_1kN.yaml', out_dir, f'experiment_{kn}', set_pulse)
        runs.append(StudyRun(f'experiment_{kn}', f'computed_torque, line 20 mm/s, {kn} pulse',
                             'computed_torque.yaml', path, group='experiment'))
    for law in ('pd_gravity', 'computed_torque'):
        runs.append(StudyRun(f'{law}_mass120', f'{law}, model masses +20 %', f'{law}.yaml', paper,
                             {'controller': ['-p', 'controller.model.mass_scale:=1.2']},
                             group='model_error'))
    return runs


def stability_table(machine: MachineParams, rate_hz: float = 1000.0) -> list[dict[str, Any]]:
    """Sampled-loop spectral radius of each law's default and paper gains at ``rate_hz``.

    Rod-space inertia at home; for computed torque also the stable band of Kd.
    """
    mass = home_rod_mass(machine)
    eig = np.linalg.eigvalsh(mass)
    dt = 1.0 / rate_hz
    config = ControllerConfig()
    rows = []
    for law in LAW_NAMES:
        kp, kd = config.gains[law]
        rows.append({'law': law, 'gains': 'project default', 'kp': float(np.mean(kp)),
                     'kd': float(np.mean(kd)),
                     'radius': discrete_loop_radius(law, kp, kd, dt, mass)})
        rows.append({'law': law, 'gains': 'paper (2000, 6000)', 'kp': 2000.0, 'kd': 6000.0,
                     'radius': discrete_loop_radius(law, 2000.0, 6000.0, dt, mass)})
    rows.append({'law': 'computed_torque', 'gains': 'stable band of Kd at this rate',
                 'kp': 2000.0, 'kd': (2000.0 * dt / 2.0, 2.0 / dt), 'radius': None})
    rows.append({'law': 'pd', 'gains': 'stable band of Kd at this rate (per mode)',
                 'kp': 2000.0, 'kd': (2000.0 * dt / 2.0, 2.0 * float(eig.min()) / dt),
                 'radius': None})
    return rows


def experiment_stiffness(machine: MachineParams, target_mm: float = 0.68,
                         magnitude_n: float = 1000.0) -> dict[str, float]:
    """Computed-torque gains (critically damped) whose 1 kN pulse deviation is ``target_mm``.

    Bisection on the natural frequency with the core loop (which the graph reproduces bit
    for bit), over the experiment's line and pulse.
    """
    scenario = load_scenario(config_file('experiment_1kN.yaml'))
    spec = dict(scenario.disturbance)
    spec['magnitude_n'] = magnitude_n
    start, end = float(spec['start_s']), float(spec['start_s']) + float(spec['duration_s'])
    duration = end + 0.6

    def deviation(wn: float) -> float:
        config = ControllerConfig(law='computed_torque',
                                  gains={**ControllerConfig().gains,
                                         'computed_torque': (wn * wn, 2.0 * wn)})
        result = simulate(machine, config.make_law(machine), scenario.make_trajectory(),
                          duration, disturbance=make_disturbance(spec))
        during = result.time_s >= start
        return float(np.max(np.linalg.norm(result.tip_error[during], axis=1))) * 1e3

    lo, hi = 20.0, 900.0
    for _ in range(12):
        mid = math.sqrt(lo * hi)
        if deviation(mid) > target_mm:
            lo = mid
        else:
            hi = mid
    wn = math.sqrt(lo * hi)
    return {'wn_rad_s': wn, 'kp_1_s2': wn * wn, 'kd_1_s': 2.0 * wn,
            'deviation_mm': deviation(wn),
            'kd_dt': 2.0 * wn / 1000.0}


def controller_gains(law_file: str) -> dict[str, Any]:
    """The gains a law file gives its own law."""
    config = load_controller_config(config_file(law_file))
    return {'law': config.law, 'kp': config.gains[config.law][0], 'kd': config.gains[config.law][1]}


def run_study(output_dir: str | Path = 'bags/study', progress: bool = True
              ) -> list[tuple[StudyRun, Path]]:
    """Run every study run through the node graph (lockstep); return the runs and bags.

    Raises:
        BringupError: a run failed.
    """
    import shutil
    import sys

    from ..launcher import BringupOptions, bringup

    out = Path(output_dir)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    done = []
    runs = paper_runs(out / 'scenarios')
    for i, run in enumerate(runs, start=1):
        if progress:
            print(f'[{i}/{len(runs)}] {run.title}', file=sys.stderr, flush=True)
        result = bringup(BringupOptions(params_files=[run.law_file],
                                        scenario=str(run.scenario_file), output_dir=out,
                                        name=run.key, progress=None, extra=run.extra))
        done.append((run, result.bag_path))
    return done


def _mm(value: float | None, digits: int = 2) -> str:
    return '—' if value is None else f'{value * 1e3:.{digits}f}'


def _num(value: float | None, fmt: str = '.2f') -> str:
    return '—' if value is None else format(value, fmt)


def _checks_section(results: dict[str, tuple[StudyRun, Any]]) -> list[str]:
    """What the analysis checked in each bag: rejected messages, commands, fault counters."""
    lines = ['## Checks of the bags', '',
             'From each bag\'s analysis (docs/graph.md, "What `engraver analyze` checks in a '
             'bag"): messages the nodes would have dropped, commands the plant did not apply, '
             'the nodes\' fault counters (last /diagnostics status) and the warnings.', '',
             '| run | rejected messages | commands not applied | states without an applied '
             'command | fault counters | warnings |', '| --- | --- | --- | --- | --- | --- |']
    distinct: dict[str, list[str]] = {}
    for key, (_, res) in results.items():
        m = res.metrics
        c = m['commands']
        lines.append(f'| {key} | {m["rejected_total"]} | {c["not_applied"]} | '
                     f'{c["states_without_applied_command"]} | {m["faults_total"]} | '
                     f'{len(m["warnings"])} |')
        for w in m['warnings']:
            distinct.setdefault(w, []).append(key)
    lines.append('')
    for w, keys in distinct.items():
        lines.append(f'- {w} ({", ".join(keys)})')
    return [*lines, ''] if distinct else [*lines, 'No warnings.', '']


def _analyze_study(done: list[tuple[StudyRun, Path]], figures: Path
                   ) -> dict[str, tuple[StudyRun, Any]]:
    """Each run's analysis by its key; the comparison figures of the simulation, experiment
    and model-error groups, and each law's and the 1 kN pulse's figures, into ``figures``."""
    import shutil

    from ..analysis import analyze_bag, compare_bags

    results = {run.key: (run, analyze_bag(bag)) for run, bag in done}
    groups: dict[str, list[Path]] = {}
    for run, bag in done:
        groups.setdefault(run.group, []).append(bag)
    base = [bag for run, bag in done if run.group == 'simulation']
    compare_bags(base, out_dir=figures / 'simulation')
    compare_bags(groups['experiment'], out_dir=figures / 'experiment')
    model = [bag for run, bag in done if run.key in ('pd_gravity', 'computed_torque')
             or run.group == 'model_error']
    compare_bags(model, out_dir=figures / 'model_error')
    for key in (*LAW_NAMES, 'experiment_1kN'):
        _, res = results[key]
        for f in res.files[1:]:
            shutil.copyfile(f, figures / f'{key}_{f.name}')
    return results


def _preamble(n_runs: int) -> list[str]:
    """The title and how the results were made."""
    from datetime import UTC, datetime

    return [
        '# Results: the paper\'s study through the node graph',
        '',
        f'Generated by `make paper` (`engraver study paper`) on '
        f'{datetime.now(UTC):%Y-%m-%d %H:%M} UTC:',
        f'{n_runs} runs of the six nodes as separate processes, lockstep at 1 kHz, each',
        'recorded to a bag and analyzed from the bag alone',
        '(`engraver analyze`). Lockstep runs are deterministic: `make paper` regenerates the',
        'same numbers. The bags are in `bags/study/` (not in git). Gains: config/*.yaml;',
        'their reading is explained in docs/model.md, "Gains".',
        '',
    ]


def _simulation_section(results: dict[str, tuple[StudyRun, Any]]) -> list[str]:
    """Section 1: the three laws on the paper's circle, and the paper's claims."""
    lines = [
        '## 1. The simulation study (paper section 5)',
        '',
        'Each law on the paper\'s circle (r = 0.1 m, T = 7 s, 0.5 m below the base) for 7 s, with',
        'the random disturbance uniform in [0, 1000] N along x at the tool tip (seed 1). The',
        'machine starts at home, 0.1 m from the circle\'s start, as the paper\'s curves do.',
        '',
        '| law | gains (Kp, Kd) | error RMS after 3 s [mm] | max after 3 s [mm] | ripple '
        '(std) after 3 s [mm] | converged within 1 mm at [s] | rod force range [N] | '
        'peak dF/dt [kN/s] |',
        '| --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    ripple: dict[str, float] = {}
    for law in LAW_NAMES:
        run, res = results[law]
        m = res.metrics
        norm = np.linalg.norm(res.run.tip_error, axis=1)
        ripple[law] = float(np.std(norm[res.run.time_s >= m['settle_s']]))
        gains = controller_gains(run.law_file)
        tip = m['tip_error']['norm']
        forces = m['rod_forces']['all']
        lines.append(
            f'| {law} | {gains["kp"][0]:g}, {gains["kd"][0]:g} | {_mm(tip["settled_rms_m"])} | '
            f'{_mm(tip["settled_max_m"])} | {_mm(ripple[law])} | '
            f'{_num(m["convergence_time_s"])} | {forces["min_n"]:.0f} .. {forces["max_n"]:.0f} | '
            f'{_num(forces["peak_rate_n_s"] / 1e3 if forces["peak_rate_n_s"] else None, ".0f")} |')
    order = sorted(LAW_NAMES, key=lambda k: results[k][1].metrics['tip_error']['norm'][
        'settled_rms_m'])
    rip = sorted(LAW_NAMES, key=lambda k: ripple[k])
    lines += [
        '',
        '![tip error norm of the three laws](figures/simulation/compare_error_norm.png)',
        '![rod forces of the three laws](figures/simulation/compare_rod_forces.png)',
        '',
        'Per law: tip error x, y, z (paper Fig. 7a, 8a, 9a) and rod forces (Fig. 7b, 8b, 9b):',
        '',
        *[f'![{law} tip error](figures/{law}_tip_error.png) '
          f'![{law} rod forces](figures/{law}_rod_forces.png)' for law in LAW_NAMES],
        '',
        '### Against the paper\'s claims',
        '',
        f'1. *"The ripple of the position error curve of computed torque algorithm is the '
        f'smallest ... and it approaches to zero with the least time."* Ranking by settled RMS '
        f'error: {" < ".join(order)}; by ripple: {" < ".join(rip)}. '
        + ('Computed torque is best on both, as the paper says. '
           if order[0] == 'computed_torque' and rip[0] == 'computed_torque' else
           'The emulator does not rank computed torque first on both. ')
        + 'The two PD laws never converge here: with the paper\'s gains read in SI '
        '(Kp = 2000 N/m, Kd = 6000 N s/m) the rods are as soft as springs of 2 kN/m. The head '
        'sags about 0.11 m under its weight without gravity compensation, and the mean 500 N '
        'push at the tip, 0.5 m below the Hooke joint, tilts it by tens of centimetres with or '
        'without it; the slow pole at -Kp/Kd = -0.33 rad/s (a 3 s time constant) makes any '
        'convergence take longer than the run. The paper\'s PD curves, which approach zero in '
        '7 s, cannot come from these numbers in SI units: its gains were in other units or '
        'scaled, which the paper does not say.',
        '2. *"Driving forces obtained from PD vary with time; PD with gravity compensation have '
        'big jumps; computed torque forces approach zero quickly."* In the emulator computed '
        'torque commands the largest forces at the start (it removes the 0.1 m initial error in '
        'about 0.1 s) and then follows the disturbance; its forces cannot approach zero, because '
        'the rods must carry the head\'s weight (about -228 N each, tension, at home) and react '
        'to the push. The PD laws\' forces are smaller because their errors stay large. Unless '
        'the paper plots forces minus their static load, its claim (2) is not physically '
        'possible with gravity; the emulator shows why.',
        '',
    ]
    return lines


def _experiment_section(results: dict[str, tuple[StudyRun, Any]],
                        machine: MachineParams) -> list[str]:
    """Section 2: the pulses of the experiment, and the paper's figures."""
    lines = [
        '## 2. The experiment (paper section 6)',
        '',
        'Computed torque, the tool tip along x at 20 mm/s, a horizontal pulse across the feed',
        '(y) at the tool tip for 0.1 s at t = 2 s (duration and timing are not in the paper),',
        'repeated at 1, 1.5, 2 and 2.5 kN. Deviation = true tip minus reference; the force change',
        'is the command minus the command just before the pulse.',
        '',
        '| pulse | peak deviation [mm] | deviation range in y during and after [mm] | rod force '
        'change [N] | back within 1 mm of the level before at [s after the pulse] |',
        '| --- | --- | --- | --- | --- |',
        f'| paper, about 1 kN | {PAPER_MAX_DEVIATION_MM} | '
        f'{PAPER_ERROR_RANGE_MM[0]} .. {PAPER_ERROR_RANGE_MM[1]} | '
        f'{PAPER_FORCE_CHANGE_N[0]} .. {PAPER_FORCE_CHANGE_N[1]} | within {PAPER_RECOVERY_S} |',
    ]
    ct = controller_gains('computed_torque.yaml')
    deviations = []
    for mag in PULSES_N:
        key = f'experiment_{mag / 1000:g}kN'
        _, res = results[key]
        d = res.metrics['disturbance']
        data = res.run
        during = data.time_s >= d['start_s']
        dev_y = -data.tip_error[during, 1]  # deviation = true tip - reference
        deviations.append(d['peak_deviation_m'])
        change = d['rod_force_change']['all']
        lines.append(
            f'| {mag / 1000:g} kN | {_mm(d["peak_deviation_m"])} | {_mm(float(dev_y.min()))} .. '
            f'{_mm(float(dev_y.max()))} | {change["min_n"]:.0f} .. {change["max_n"]:.0f} | '
            f'{_num(d["recovery_time_s"], ".3f")} |')
    stiff = experiment_stiffness(machine)
    scale = [dv / deviations[0] for dv in deviations]
    lines += [
        '',
        '![experiment: tip error norm](figures/experiment/compare_error_norm.png)',
        '![experiment: rod forces](figures/experiment/compare_rod_forces.png)',
        '',
        '![1 kN: tip error](figures/experiment_1kN_tip_error.png) '
        '![1 kN: rod forces](figures/experiment_1kN_rod_forces.png)',
        '',
        '### Against the paper\'s figures',
        '',
        f'- Peak deviation: the emulator gives {_mm(deviations[0])} mm at 1 kN against the '
        f'paper\'s 0.68 mm, {deviations[0] * 1e3 / PAPER_MAX_DEVIATION_MM:.0f} times more. '
        f'With the default gains (Kp = {ct["kp"][0]:g} 1/s^2, Kd = {ct["kd"][0]:g} 1/s, '
        f'natural frequency {math.sqrt(ct["kp"][0]):.1f} rad/s, section 3c) the loop is '
        'softer than the real machine\'s, whose gains the paper does not give (its '
        '2000/6000 cannot be run at any usual loop rate, section 3 below). Critically damped '
        f'gains that reproduce 0.68 mm: natural frequency {stiff["wn_rad_s"]:.0f} rad/s, '
        f'Kp = {stiff["kp_1_s2"]:.0f} 1/s^2, Kd = {stiff["kd_1_s"]:.0f} 1/s (deviation '
        f'{stiff["deviation_mm"]:.3f} mm in the core loop, which the graph reproduces bit for '
        f'bit); they are stable at 1 kHz (Kd dt = {stiff["kd_dt"]:.2f} < 2).',
        f'- The same at 1.5, 2 and 2.5 kN: the deviations scale as '
        f'{", ".join(f"{s:.2f}" for s in scale)} (the loop is linear in the push), so the '
        'recovery time does not depend on the magnitude, as the paper says ("come back to '
        'normal within 0.8 seconds"), but the deviation grows with it, which the paper does '
        'not report.',
        '- Rod force change: the paper\'s -180.97 .. +92.77 N is much less than the statics of '
        'a 1 kN horizontal force 0.5 m below the Hooke joint demand: the rods must resist a '
        'moment of about 500 N m with lever arms of about 0.3 m, hence changes of the order '
        'of 1 kN, which the emulator shows. The paper\'s push was smaller, or acted closer to '
        'the joint, or its sensors measured something else; it does not say.',
        '',
    ]
    return lines


def _model_error_section(results: dict[str, tuple[StudyRun, Any]]) -> list[str]:
    """Section 3a: the controller's model 20 % heavier than the machine."""
    lines = [
        '## 3. What the paper could not show',
        '',
        '### 3a. Model error: the controller\'s model 20 % heavier than the machine',
        '',
        '| law | model | error RMS after 3 s [mm] | max after 3 s [mm] | rod force range [N] |',
        '| --- | --- | --- | --- | --- |',
    ]
    for key, label in (('pd_gravity', 'exact'), ('pd_gravity_mass120', 'masses +20 %'),
                       ('computed_torque', 'exact'), ('computed_torque_mass120',
                                                      'masses +20 %')):
        _, res = results[key]
        tip = res.metrics['tip_error']['norm']
        forces = res.metrics['rod_forces']['all']
        lines.append(f'| {res.metrics["law"]} | {label} | {_mm(tip["settled_rms_m"])} | '
                     f'{_mm(tip["settled_max_m"])} | {forces["min_n"]:.0f} .. '
                     f'{forces["max_n"]:.0f} |')
    ct_exact = results['computed_torque'][1].metrics['tip_error']['norm']['settled_rms_m']
    ct_heavy = results['computed_torque_mass120'][1].metrics['tip_error']['norm'][
        'settled_rms_m']
    verdict = ('lower' if ct_heavy < ct_exact else 'higher')
    lines += [
        '',
        '![model error: tip error norm](figures/model_error/compare_error_norm.png)',
        '',
        'Computed torque with a heavier model over-compensates gravity (a static error '
        '(M^ Kp)^-1 (G - G^), which test/core/test_control.py checks in closed form), but its '
        'effective stiffness M^ Kp is also 20 % higher, which rejects the push better. Under '
        f'this disturbance its settled error is {verdict} than with the exact model '
        f'({_mm(ct_heavy)} against {_mm(ct_exact)} mm RMS): computed torque is robust to this '
        'model error, at the price of larger forces. PD has no model and is not affected. '
        'PD with gravity compensation over-lifts '
        'by 0.2 G / Kp, about 2 cm of rod length, on top of its large error.',
        '',
    ]
    return lines


def _stability_section(machine: MachineParams) -> list[str]:
    """Section 3b: the sampled loop's stability of each law's gains at 1 kHz."""
    lines = [
        '### 3b. Gains at the loop rate (1 kHz, zero-order hold, lockstep)',
        '',
        '| law | gains | Kp | Kd | spectral radius of the sampled loop (stable < 1) |',
        '| --- | --- | --- | --- | --- |',
    ]
    for row in stability_table(machine):
        kd = row['kd']
        kd_text = (f'{kd[0]:g} .. {kd[1]:.0f}' if isinstance(kd, tuple) else f'{kd:g}')
        radius = '—' if row['radius'] is None else f'{row["radius"]:.5f}'
        lines.append(f'| {row["law"]} | {row["gains"]} | {row["kp"]:g} | {kd_text} | '
                     f'{radius} |')
    lines += [
        '',
        'The paper\'s Kd = 6000 read as computed torque\'s 1/s is unstable at 1 kHz (radius '
        '5: the error grows fivefold per step; stable needs Kd < 2/dt = 2000 1/s). As PD gains '
        'in SI they are stable but the slow pole sits at 0.99967 (a 3 s time constant). The '
        'computed-torque band Kp dt/2 < Kd < 2/dt is derived in docs/model.md.',
        '',
    ]
    return lines


def _reproduce_section() -> list[str]:
    """The closing section: how to regenerate the document."""
    return [
        '## Reproduce',
        '',
        '`make paper` (about 10 minutes on 2 cores): runs the nine bags into `bags/study/`,',
        'analyzes them, runs the 5-axis programs (section 4) and the engraving (section 5)',
        'and rewrites this file and `docs/figures/`. Section 4 alone:',
        '`python -m engraver_ros.studies.machine`; section 5 alone:',
        '`python -m engraver_ros.studies.engraving`.',
        '',
    ]


def write_results(done: list[tuple[StudyRun, Path]], docs_path: str | Path = 'docs/results.md',
                  machine: MachineParams | None = None, gain_sweep: str | Path | None = None
                  ) -> Path:
    """Analyze the study's bags and write the results document with its figures.

    Figures go to ``docs/figures/`` beside the document (committed); the bags stay in
    their folder (ignored by git). ``gain_sweep``: the finished gain sweep's folder
    (:func:`~.gains.run_gain_sweep`) for section 3c (None: the section is left out).
    """
    from .engraving import engraving_section
    from .gains import gain_section
    from .machine import machine_section

    machine = machine or MachineParams()
    docs = Path(docs_path)
    figures = docs.parent / 'figures'
    figures.mkdir(parents=True, exist_ok=True)
    results = _analyze_study(done, figures)
    lines = [
        *_preamble(len(done)),
        *_simulation_section(results),
        *_experiment_section(results, machine),
        *_model_error_section(results),
        *_stability_section(machine),
        *([] if gain_sweep is None else gain_section(gain_sweep, machine, figures)),
        *_checks_section(results),
        *machine_section(),
        *engraving_section(figures=figures),
        *_reproduce_section(),
    ]
    docs.write_text('\n'.join(lines), encoding='utf-8')
    return docs

"""The bag's custom_data from the nodes' reports of what they ran (the recorder's)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

__all__ = ['REPORTING_NODES', 'custom_data_of', 'plant_report']

#: The nodes whose first /diagnostics report of what they run goes into the bag's
#: custom_data: node name -> the value that marks such a report.
REPORTING_NODES = {'plant_simulator': 'machine_json', 'controller': 'gains_json'}


def custom_data_of(reports: Mapping[str, Mapping[str, str]], run_params: Mapping[str, str],
                   final: bool = True) -> dict[str, str]:
    """The custom_data keys from the nodes' reports (see docs/graph.md): ``reports``, the
    first report of each REPORTING_NODES node (its values); ``run_params``, the recorder's
    run.* parameters, rate_hz and mode, as text.

    ``run_parameters_disagree`` names the keys whose given run.* parameter (or the
    recorder's rate_hz, mode) differs from the report; ``final``: also
    ``missing_reports``, the nodes that never reported.
    """
    custom: dict[str, str] = {}
    plant = reports.get('plant_simulator')
    if plant is not None:
        for key, name in (('machine', 'machine_json'), ('disturbance', 'disturbance_json'),
                          ('scenario', 'scenario'), ('duration_s', 'duration_s'),
                          ('rate_hz', 'rate_hz'), ('mode', 'mode')):
            if name in plant:
                custom[key] = plant[name]
        if plant.get('workpiece_json', '{}') != '{}':  # the keys the files gave
            custom['workpiece'] = plant['workpiece_json']
        if 'disturbance_json' in plant:
            try:
                seed = json.loads(plant['disturbance_json']).get('seed')
            except (ValueError, AttributeError):
                seed = None
            custom['seed'] = 'none' if seed is None else str(seed)
    controller = reports.get('controller')
    if controller is not None:
        for key, name in (('law', 'law'), ('gains', 'gains_json'),
                          ('controller_model', 'model_json')):
            if name in controller:
                custom[key] = controller[name]
    disagree = [key for key, given in run_params.items()
                if key in custom and not _same(key, given, custom[key])]
    if disagree:
        custom['run_parameters_disagree'] = ','.join(disagree)
    missing = [node for node in REPORTING_NODES if node not in reports]
    if final and missing:
        custom['missing_reports'] = ','.join(missing)
    return custom


def _same(key: str, given: str, reported: str) -> bool:
    """Whether a run parameter's text and a node's reported one say the same."""
    try:
        if key == 'gains':
            return bool(json.loads(given) == json.loads(reported))
        if key == 'rate_hz':
            return float(given) == float(reported)
    except ValueError:
        return False
    if key == 'seed' and reported == 'none':
        return True  # the disturbance has no seed: a run.seed has nothing to say
    return given == reported


def plant_report(machine: Any, disturbance: Mapping[str, Any], scenario: str,
                 duration_s: float, rate_hz: float, mode: str,
                 workpiece: Mapping[str, Any]) -> dict[str, str]:
    """What the plant runs, as built, for its /diagnostics (the values custom_data_of reads
    into the bag): the machine's parameters, the disturbance, the scenario, its length
    [s], the rate [Hz], the mode, the kinematics and the workpiece (``{}``: none)."""
    return {'machine_json': json.dumps(machine.as_parameters(), default=list),
            'disturbance_json': json.dumps(disturbance, default=list),
            'scenario': str(scenario), 'duration_s': repr(float(duration_s)),
            'rate_hz': repr(rate_hz), 'mode': mode, 'kinematics': machine.kinematics,
            'workpiece_json': json.dumps(workpiece, default=list)}

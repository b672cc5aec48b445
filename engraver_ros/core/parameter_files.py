"""The graph's parameter files, strictly: every key known, every machine value given.

This module is the one static description of every node's parameters (no rclpy: the
`engraver` command checks files with it before any node starts, and the nodes check their
overrides against it). ``test/nodes/test_strict_params.py`` instantiates every node and compares
its declared parameters with :data:`NODE_PARAMETERS`, so the table stays true.

The rules (docs/graph.md, "Parameter files are strict"):

- A file must exist, be YAML, and hold ``<section>: {ros__parameters: {...}}`` mappings;
  a value may not be null, and an array holds values of one type (as rcl requires).
- ``/**`` (and ``/*``) sections reach every node: each key must be a parameter of at least
  one node of the graph (:data:`GRAPH_PARAMETERS`).
- A section named after a node (``controller``, ``/controller``, ``/ns/controller``) reaches
  that node only: each key must be one of that node's parameters. A section naming no
  node of the graph is an error.
- Each node also checks its own overrides at start-up (``nodes.parameters.check_overrides``): a key
  under a namespace the node owns (:data:`OWNED_NAMESPACES`) that it did not declare, or a
  key no node declares, is an error. That covers ``-p name:=value`` too.
- Every ``machine.*`` value must come from a file: a node, ``load_machine_params`` and the
  `engraver` command refuse a machine with a key missing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .control import LAW_NAMES
from .params import (
    MACHINE_NAMESPACE,
    ConfigError,
    MachineParams,
    RosYamlLoader,
    read_parameter_text,
)
from .scenario import ControllerConfig, Scenario, load_controller_config, load_scenario
from .workpiece import WORKPIECE_KEYS

__all__ = [
    'GRAPH_PARAMETERS',
    'NODE_PARAMETERS',
    'OWNED_NAMESPACES',
    'RCLPY_PARAMETERS',
    'REPLACEABLE',
    'ParameterFile',
    'RunFiles',
    'namespace_of',
    'owns',
    'read_parameter_file',
    'resolve_run_files',
    'section_node',
]

#: The nodes a user's own node may take the place of (``engraver bringup --replace``,
#: the recorder's ``run.replaced``): the plant owns sim time and the recorder the bag, so
#: those two always run.
REPLACEABLE = ('controller', 'inverse_kinematics', 'trajectory_generator', 'sensor_node')

#: Parameters rclpy declares on every node itself.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')

#: Parameters of every node of a graph: the loop rate [Hz] and the run mode.
SHARED_PARAMETERS = ('rate_hz', 'mode')

MACHINE_PARAMETERS = tuple(f'{MACHINE_NAMESPACE}.{name}' for name in MachineParams.field_names())

_LAWS = ('pd', 'pd_gravity', 'computed_torque')

_DISTURBANCE = ('type', 'min_n', 'max_n', 'hold_s', 'seed', 'direction', 'magnitude_n',
                'start_s', 'duration_s', 'amplitude_n', 'frequency_hz', 'phase_rad',
                'offset_n')

_TRAJECTORY = ('type', 'radius_m', 'period_s', 'center_m', 'phase_rad', 'start_m', 'end_m',
               'feed_m_s', 'accel_m_s2', 'start_time_s', 'point_m', 'ramp_s', 'file',
               'work_offset_m', 'settle_s')


def _node(*names: Iterable[str] | str) -> frozenset[str]:
    out: set[str] = set(RCLPY_PARAMETERS) | set(SHARED_PARAMETERS)
    for item in names:
        out.update([item] if isinstance(item, str) else item)
    return frozenset(out)


#: Every parameter each node of the graph declares (test/nodes/test_strict_params.py checks it).
NODE_PARAMETERS: dict[str, frozenset[str]] = {
    'controller': _node(MACHINE_PARAMETERS, 'controller.law', 'controller.force_limit_n',
                        'wait_for_readers',
                        'controller.model.mass_scale', 'controller.model.payload_kg',
                        [f'controller.{law}.{k}' for law in _LAWS
                         for k in ('kp', 'kd', 'gantry_kp', 'gantry_kd')],
                        'reference_timeout_s', 'state_timeout_s', 'stamp_window_s'),
    'plant_simulator': _node(MACHINE_PARAMETERS, 'substeps', 'scenario.duration_s',
                             'scenario.name',
                             [f'scenario.disturbance.{k}' for k in _DISTURBANCE],
                             'initial_pose', 'wait_for_subscribers', 'wait_for_data_readers',
                             'wait_for_command_subscribers', 'wait_for_reference',
                             'start_delay_s', 'exit_when_finished', 'hold_start',
                             'command_timeout_s', 'external_wrench_hold_s',
                             'late_after_s', 'liveness_timeout_s', 'stamp_window_s',
                             [f'scenario.trajectory.{k}' for k in _TRAJECTORY],
                             [f'scenario.workpiece.{k}' for k in WORKPIECE_KEYS]),
    'trajectory_generator': _node(MACHINE_PARAMETERS, 'lead_steps', 'scenario.duration_s',
                                  'batch_period_s', 'wait_for_readers',
                                  'wait_for_status_readers', 'scenario.name',
                                  'stamp_window_s',
                                  'feed_override', 'feed_hold',
                                  [f'scenario.trajectory.{k}' for k in _TRAJECTORY]),
    'inverse_kinematics': _node(MACHINE_PARAMETERS, 'unreachable', 'stamp_window_s',
                                'wait_for_readers'),
    'sensor_node': _node(MACHINE_PARAMETERS, 'sensors.rate_hz', 'sensors.seed', 'stamp_window_s',
                         'wait_for_readers',
                         'markers.rate_hz', 'markers.path_points',
                         [f'sensors.{g}.{k}_{u}' for g, u in (('force', 'n'),
                                                              ('displacement', 'm'),
                                                              ('encoder', 'm'))
                          for k in ('noise_std', 'bias', 'resolution')]),
    'bag_recorder': _node('output_dir', 'storage', 'bag_name', 'topics', 'run.law',
                          'run.scenario', 'run.seed', 'run.gains_json', 'run.replaced',
                          'flush_period_s',
                          'stamp_window_s'),
    # the live view (bringup --view): reads the graph, needs none of its files
    'foxglove_bridge': frozenset({*RCLPY_PARAMETERS, 'host', 'port', 'client_topics',
                                  'message_backlog_size', 'request_timeout_s',
                                  'discovery_period_s', 'publish_wait_s'}),
}

#: Every parameter of the graph: what a ``/**`` section may hold.
GRAPH_PARAMETERS: frozenset[str] = frozenset().union(*NODE_PARAMETERS.values())

#: Names a node owns fully (a prefix ending in '.' is a namespace): an override there that
#: the node did not declare is an error, even if the static table were out of date.
OWNED_NAMESPACES: dict[str, tuple[str, ...]] = {
    'controller': ('controller.', 'reference_timeout_s', 'state_timeout_s',
                   'wait_for_readers'),
    'plant_simulator': ('scenario.disturbance.', 'scenario.workpiece.', 'substeps',
                        'initial_pose',
                        'wait_for_subscribers', 'wait_for_data_readers',
                        'wait_for_command_subscribers',
                        'wait_for_reference', 'start_delay_s', 'exit_when_finished',
                        'hold_start', 'command_timeout_s',
                        'external_wrench_hold_s', 'late_after_s', 'liveness_timeout_s'),
    'trajectory_generator': ('scenario.trajectory.', 'lead_steps', 'batch_period_s',
                             'wait_for_readers', 'wait_for_status_readers',
                             'feed_override', 'feed_hold'),
    'inverse_kinematics': ('unreachable', 'wait_for_readers'),
    'sensor_node': ('sensors.', 'markers.', 'wait_for_readers'),
    'bag_recorder': ('run.', 'output_dir', 'storage', 'bag_name', 'topics', 'flush_period_s'),
    'foxglove_bridge': ('host', 'port', 'client_topics', 'message_backlog_size',
                        'request_timeout_s', 'discovery_period_s', 'publish_wait_s'),
}
for _name in NODE_PARAMETERS:
    if _name not in ('bag_recorder', 'foxglove_bridge'):
        OWNED_NAMESPACES[_name] = (*OWNED_NAMESPACES[_name], f'{MACHINE_NAMESPACE}.')
    if _name != 'foxglove_bridge':  # the live view runs at no rate of its own
        OWNED_NAMESPACES[_name] = (*OWNED_NAMESPACES[_name], *SHARED_PARAMETERS)


def write_parameter_file(content: Mapping[str, Any], prefix: str) -> Path:
    """Write ``content`` (a ROS 2 parameter file's mapping) to a new temporary YAML file
    named ``<prefix>*.yaml`` and return its path; the caller removes it."""
    import tempfile

    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix=prefix, delete=False) as tmp:
        yaml.safe_dump(dict(content), tmp)
    return Path(tmp.name)


def owns(node: str, name: str) -> bool:
    """Whether parameter ``name`` lies in what ``node`` owns fully (:data:`OWNED_NAMESPACES`)."""
    return any(name.startswith(p) if p.endswith('.') else name == p
               for p in OWNED_NAMESPACES.get(node, ()))


def namespace_of(name: str) -> str:
    """The top-level namespace of a dotted parameter name (``machine.r1_m`` -> ``machine``)."""
    return name.split('.', 1)[0]


@dataclass(frozen=True)
class ParameterFile:
    """One parameter file, read and checked: its sections, flattened.

    Attributes:
        path: the file.
        sections: section name as written (``/**``, ``controller``...) -> {dotted name: value}.
        lines: dotted name -> line number of its key (1-based), per section.
    """

    path: Path
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)
    lines: dict[str, dict[str, int]] = field(default_factory=dict)

    def all_nodes(self) -> dict[str, Any]:
        """The ``/**`` and ``/*`` sections merged: what every node receives."""
        out: dict[str, Any] = {}
        for section, values in self.sections.items():
            if section_node(section) is None:
                out.update(values)
        return out

    def namespaces(self) -> set[str]:
        """Top-level namespaces of every key of every section."""
        return {namespace_of(k) for values in self.sections.values() for k in values}

    def where(self, section: str, name: str) -> str:
        """``<file>:<line>`` of key ``name`` in ``section``."""
        line = self.lines.get(section, {}).get(name)
        return f'{self.path}:{line}' if line else str(self.path)


def section_node(section: str) -> str | None:
    """The node a section is addressed to, or None for every node (``/**``, ``/*``).

    Raises:
        ConfigError: the section names no node of the graph.
    """
    last = str(section).rstrip('/').rsplit('/', 1)[-1]
    if last in ('**', '*'):
        return None
    if last not in NODE_PARAMETERS:
        raise ConfigError(f'section {section!r} names no node of the graph (nodes: '
                          f'{", ".join(NODE_PARAMETERS)}; /** reaches every node)')
    return last


def _flatten(node: yaml.Node, prefix: str, out: dict[str, yaml.Node]) -> None:
    assert isinstance(node, yaml.MappingNode)
    for key, value in node.value:
        name = f'{prefix}{key.value}'
        if isinstance(value, yaml.MappingNode):
            _flatten(value, f'{name}.', out)
        else:
            out[name] = value


def _scalar_kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    return type(value).__name__


def read_parameter_file(path: str | Path) -> ParameterFile:
    """Read a ROS 2 parameter file and check it as rcl would, and against the graph.

    Raises:
        ConfigError: the file is missing or unreadable, is not YAML (the message gives the
            line), is not ``<section>: {ros__parameters: {...}}``, holds a null value or a
            mixed-type array, or a key that no node (or not the section's node) declares.
            The message starts with the file (and line) and names the key.
    """
    path = Path(path)
    text = read_parameter_text(path)
    try:
        root = yaml.compose(text, Loader=RosYamlLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        line = f':{mark.line + 1}' if mark is not None else ''
        problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
        raise ConfigError(f'{path}{line}: not valid YAML ({problem})') from err
    if root is None:
        raise ConfigError(f'{path}: empty parameter file (expected /**: ros__parameters: ...)')
    if not isinstance(root, yaml.MappingNode):
        raise ConfigError(f'{path}:{root.start_mark.line + 1}: expected a mapping of node '
                          'names to ros__parameters')
    constructor = RosYamlLoader('')
    result = ParameterFile(path)
    for key, section in root.value:
        name = str(key.value)
        line = key.start_mark.line + 1
        params = None
        if isinstance(section, yaml.MappingNode):
            for k, v in section.value:
                if k.value != 'ros__parameters':
                    raise ConfigError(f'{path}:{k.start_mark.line + 1}: section {name!r}: '
                                      f'unexpected key {k.value!r} (only ros__parameters)')
                params = v
        if not isinstance(params, yaml.MappingNode):
            raise ConfigError(f'{path}:{line}: section {name!r} has no ros__parameters '
                              'mapping')
        try:
            node = section_node(name)
        except ConfigError as err:
            raise ConfigError(f'{path}:{line}: {err}') from None
        flat: dict[str, yaml.Node] = {}
        _flatten(params, '', flat)
        values: dict[str, Any] = {}
        lines: dict[str, int] = {}
        known = GRAPH_PARAMETERS if node is None else NODE_PARAMETERS[node]
        for dotted, value_node in flat.items():
            where = f'{path}:{value_node.start_mark.line + 1}'
            if dotted not in known:
                whose = ('no node of the graph declares it' if node is None
                         else f'node {node} has no such parameter')
                raise ConfigError(f'{where}: unknown parameter {dotted} ({whose})')
            value = constructor.construct_object(value_node, deep=True)
            if value is None:
                raise ConfigError(f'{where}: parameter {dotted} has no value')
            if isinstance(value, list):
                kinds = {_scalar_kind(v) for v in value}
                if len(kinds) > 1:
                    raise ConfigError(f'{where}: parameter {dotted}: an array must hold '
                                      f'values of one type, got {", ".join(sorted(kinds))}')
            values[dotted] = value
            lines[dotted] = value_node.start_mark.line + 1
        result.sections.setdefault(name, {}).update(values)
        result.lines.setdefault(name, {}).update(lines)
    return result


def merged(files: Sequence[ParameterFile], prefix: str) -> dict[str, Any]:
    """The ``/**`` values under ``prefix.`` of ``files`` merged in order (later win), unprefixed."""
    out: dict[str, Any] = {}
    head = f'{prefix}.'
    for f in files:
        for k, v in f.all_nodes().items():
            if k.startswith(head):
                out[k[len(head):]] = v
    return out


#: The namespaces `engraver simulate` reads (it runs the core loop, no node).
RUN_NAMESPACES = ('machine', 'controller', 'scenario')
#: The node parameters the core loop reads too, as their node takes them at the start.
LOOP_NODE_PARAMETERS = ('feed_override',)


@dataclass(frozen=True)
class RunFiles:
    """The files of one run (`engraver simulate` or `engraver bringup`), classified and loaded.

    A file is classified by the top-level namespaces of its keys: one holding ``machine.*``
    keys is a machine file, ``controller.*`` a controller file, ``scenario.*`` a scenario
    file (a file may be all three). The machine, the controller and the scenario are each
    merged from the files of their class in order (later files win, as ROS 2 does), and a
    default file is added only for a class no file holds.

    Attributes:
        machine, controller, scenario: what the run uses.
        machine_files, controller_files, scenario_files: where each came from.
        files: every file, in the order the nodes get them (defaults first).
    """

    machine: MachineParams
    controller: ControllerConfig
    scenario: Scenario
    machine_files: tuple[Path, ...]
    controller_files: tuple[Path, ...]
    scenario_files: tuple[Path, ...]
    files: tuple[Path, ...]
    values: dict[str, dict[str, Any]] = field(default_factory=dict)

    def with_kinematics(self, kinematics: str, file: Path) -> RunFiles:
        """This run with ``machine.kinematics`` set to ``kinematics`` by ``file`` (a
        parameter file holding just that key, which the caller wrote), given last so that
        it wins for every node.

        Raises:
            ConfigError: ``kinematics`` is not a mode.
        """
        try:
            machine = dataclasses.replace(self.machine, kinematics=kinematics)
        except ValueError as err:
            raise ConfigError(f'--kinematics: {err}') from err
        return dataclasses.replace(self, machine=machine,
                                   machine_files=(*self.machine_files, file),
                                   files=(*self.files, file))

    def node_value(self, node: str, name: str, default: Any = None) -> Any:
        """The value node ``node`` gets for ``name`` from the files (its sections win)."""
        return self.values.get(node, {}).get(name, default)


def _check_keys(pf: ParameterFile, command: str, set_by: Mapping[str, str]) -> None:
    """Raise ConfigError for a key of ``pf`` in the wrong section, set by the command
    itself, or (``simulate``) read by no part of the core loop."""
    for section, values in pf.sections.items():
        node = section_node(section)
        for name in values:
            where = pf.where(section, name)
            ns = namespace_of(name)
            if node is not None and ns in ('machine', 'scenario'):
                raise ConfigError(f'{where}: {name} must be under /** (the machine and the '
                                  f'scenario are shared by every node), not {section!r}')
            if name in set_by:
                raise ConfigError(f'{where}: {name} is set by {set_by[name]}; remove it '
                                  'from the file')
            if (command == 'simulate' and ns not in RUN_NAMESPACES
                    and name not in LOOP_NODE_PARAMETERS):
                raise ConfigError(f'{where}: {name} is a node parameter that `engraver '
                                  'simulate` does not read (it runs the core loop only: '
                                  f'{", ".join(f"{n}.*" for n in RUN_NAMESPACES)}, '
                                  f'{", ".join(LOOP_NODE_PARAMETERS)})')


def resolve_run_files(params_files: Sequence[str], *, find: Callable[[str], Path],
                      machine: str | None = None, scenario: str | None = None,
                      law: str | None = None, command: str = 'bringup',
                      set_by: Mapping[str, str] | None = None) -> RunFiles:
    """Classify, check and load the files of a run; simulate and bringup share this.

    Args:
        params_files: the ``--params-file`` files, in order.
        find: a name of the config folder, or a path -> the file (raises FileNotFoundError).
        machine, scenario: ``--machine`` and ``--scenario`` (None: not given).
        law: ``--law`` (None: the files' ``controller.law``); picks the default controller
            file ``<law>.yaml`` when no file holds ``controller.*``.
        command: ``simulate`` refuses any key outside machine, controller and scenario (it
            runs no node and would ignore them); ``bringup`` passes them to the nodes.
        set_by: parameters the command sets itself -> its option (a file setting one is an
            error, as the command line would override it without a word).

    Raises:
        ConfigError: a file is missing or bad, a key is unknown or misplaced, a machine key
            is missing, or the machine, controller or scenario is invalid (one line,
            naming the file, its line and the key).
    """
    def read(name: str) -> ParameterFile:
        try:
            path = find(name)
        except FileNotFoundError as err:
            raise ConfigError(f'{name}: no such parameter file ({err})') from err
        return read_parameter_file(path)

    given = [read(f) for f in ([machine] if machine else []) + ([scenario] if scenario else [])
             + list(params_files)]
    for pf in given:
        _check_keys(pf, command, set_by or {})
    defaults = []
    if not any('machine' in pf.namespaces() for pf in given):
        defaults.append(read('machine.yaml'))
    if not any('controller' in pf.namespaces() for pf in given):
        defaults.append(read(f'{law or "computed_torque"}.yaml'))
    if not any('scenario' in pf.namespaces() for pf in given):
        defaults.append(read('paper_simulation.yaml'))
    files = [*defaults, *given]
    of = {ns: [pf for pf in files if ns in pf.namespaces()] for ns in RUN_NAMESPACES}
    names = {ns: ', '.join(str(pf.path) for pf in of[ns]) for ns in RUN_NAMESPACES}
    machine_params = MachineParams.from_mapping(merged(of['machine'], MACHINE_NAMESPACE),
                                                source=names['machine'], complete=True)
    controller = load_controller_config(*[pf.path for pf in of['controller']])
    try:
        for name in LAW_NAMES:
            controller.make_law(machine_params, name)
    except ValueError as err:
        raise ConfigError(f'{names["controller"]}: controller.{err}') from err
    scen = load_scenario(*[pf.path for pf in of['scenario']])
    per_node: dict[str, dict[str, Any]] = {}
    for node in NODE_PARAMETERS:
        per_node[node] = {}
        for pf in files:
            for section, vals in pf.sections.items():
                if section_node(section) in (None, node):
                    per_node[node].update({k: v for k, v in vals.items()
                                           if k in NODE_PARAMETERS[node]})
    return RunFiles(machine=machine_params, controller=controller, scenario=scen,
                    machine_files=tuple(pf.path for pf in of['machine']),
                    controller_files=tuple(pf.path for pf in of['controller']),
                    scenario_files=tuple(pf.path for pf in of['scenario']),
                    files=tuple(pf.path for pf in files), values=per_node)

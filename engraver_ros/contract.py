"""The graph's contract, free of rclpy: the joints, which of them a message must name in
each kinematic mode, the rule by which every joint message is read, and the stamps (a
step's sim time in whole nanoseconds).

A JointState or JointTrajectory of the control path identifies its joints by name, in any
order (docs/graph.md, "Joints by name"). ``head_only`` drives the three rods: a message
names them, and the gantry's joints may be absent (read as 0: clamped at home) or present.
``tcp`` drives all five, and a message names all five. Unknown or repeated names, a
missing driven joint, or a field whose length differs from the names' is refused, with
the reason. The messages are ROS 2 Jazzy's (:func:`graph_typestore`: their definitions, as the
nodes decode raw CDR and the bags embed them).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from functools import cache
from typing import TYPE_CHECKING, Any, cast

import numpy as np

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['GANTRY_NAMES', 'JOINT_NAMES', 'MODES', 'NS_PER_S', 'ROD_NAMES', 'TIP_JOINT',
           'BadMessage', 'driven_joints', 'graph_typestore', 'msgtypes_source',
           'read_joint_values', 'stamp_ns', 'step_of', 'step_stamp', 'typestore', 'typestore_of']

#: The machine's joints, in the order every value tuple of the package uses: the gantry
#: axes [m, axis force N], then the rods [m, rod force N].
JOINT_NAMES = ('gantry_x', 'gantry_y', 'rod_1', 'rod_2', 'rod_3')
#: The gantry's joints and the head's (the rods).
GANTRY_NAMES = JOINT_NAMES[:2]
ROD_NAMES = JOINT_NAMES[2:]
#: The joint name of the tool tip in tip/reference.
TIP_JOINT = 'tool_tip'
#: Run modes: the plant owns sim time and waits for each command, or steps on a wall timer.
MODES = ('lockstep', 'realtime')

#: The joints each kinematic mode drives: a joint message must name every one of them.
_DRIVEN = {'head_only': ROD_NAMES, 'tcp': JOINT_NAMES}

Vec5 = tuple[float, float, float, float, float]

NS_PER_S = 1_000_000_000


def step_stamp(step: int, rate_hz: float) -> int:
    """Sim time of step ``step`` at ``rate_hz`` [ns], exact for rates that divide 1e9."""
    return round(step * NS_PER_S / rate_hz)


def step_of(stamp: int, rate_hz: float) -> int:
    """The step index whose sim time is ``stamp`` [ns] (nearest)."""
    return round(stamp * rate_hz / NS_PER_S)


def stamp_ns(time: Any) -> int:
    """A builtin_interfaces/Time (``sec``, ``nanosec``: rclpy's or rosbags') in ns."""
    return int(time.sec) * NS_PER_S + int(time.nanosec)


class BadMessage(ValueError):
    """An incoming message that must be dropped (the reason goes to /diagnostics).

    Attributes:
        reason: a short key for the drop counter (``dropped_<what>_<reason>``), or '' to
            let the receiver choose it.
    """

    def __init__(self, message: str, reason: str = '') -> None:
        super().__init__(message)
        self.reason = reason


def driven_joints(mode: str) -> tuple[str, ...]:
    """The joints a message must name in kinematic mode ``mode`` (head_only: the rods).

    Raises:
        ValueError: ``mode`` is not head_only or tcp.
    """
    try:
        return _DRIVEN[mode]
    except KeyError:
        raise ValueError(f'mode: {mode!r} is not one of {", ".join(_DRIVEN)}') from None


def read_joint_values(names: Sequence[str], values: Any, what: str,
                      mode: str = 'tcp') -> Vec5:
    """The five joints' values of one field of a joint message, in :data:`JOINT_NAMES`
    order (plain floats), by name; a gantry joint a head_only message leaves out reads 0.

    Args:
        names: the message's joint names (any order).
        values: that field's values, one per name.
        what: the topic and field, for the error (``rod_forces/command.effort``).
        mode: the kinematic mode (:func:`driven_joints`).

    Raises:
        BadMessage: reason ``length_mismatch``, ``unknown_joint``, ``repeated_joint``,
            ``missing_joint`` or ``non_finite``, the message naming the joints.
    """
    vals = values.tolist() if isinstance(values, np.ndarray) else list(values)
    listed = list(names)
    if len(vals) != len(listed):
        raise BadMessage(f'{what}: {len(vals)} values for the {len(listed)} joint names '
                         f'{listed} (one value per name)', 'length_mismatch')
    out: Vec5
    if listed == _JOINT_LIST:  # the graph's own messages: no lookup
        out = (float(vals[0]), float(vals[1]), float(vals[2]), float(vals[3]),
               float(vals[4]))
    else:
        out = _by_name(listed, vals, what, mode)
    if not all(math.isfinite(v) for v in out):
        raise BadMessage(f'{what}: non-finite value in {list(out)}', 'non_finite')
    return out


_JOINT_LIST = list(JOINT_NAMES)


def _by_name(names: list[str], vals: list[Any], what: str, mode: str) -> Vec5:
    """The values of ``names`` in JOINT_NAMES order, absent optional joints 0."""
    unknown = [n for n in names if n not in JOINT_NAMES]
    if unknown:
        raise BadMessage(f'{what}: unknown joint name(s) {unknown}; the joints are '
                         f'{list(JOINT_NAMES)}', 'unknown_joint')
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise BadMessage(f'{what}: joint name(s) {repeated} given more than once',
                         'repeated_joint')
    missing = [n for n in driven_joints(mode) if n not in names]
    if missing:
        raise BadMessage(f'{what}: joint(s) {missing} missing: machine.kinematics {mode} '
                         f'drives {list(driven_joints(mode))}, got {names}', 'missing_joint')
    index = {n: i for i, n in enumerate(names)}
    g_x, g_y, r_1, r_2, r_3 = (float(vals[index[n]]) if n in index else 0.0
                               for n in JOINT_NAMES)
    return (g_x, g_y, r_1, r_2, r_3)


@cache
def typestore() -> Typestore:
    """ROS 2 Jazzy's standard message definitions as rosbags' type store, one per process:
    for a type the graph does not use (a bag's to repair, a topic a client asks the
    bridge for). Imported on first use (a node that decodes need not import the bag
    package)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@cache
def graph_typestore() -> Typestore:
    """The graph's message types (its topics' and every type they hold) as a type store of
    their own, one per process: the nodes decode raw CDR with it, the bags embed its
    definitions. They are :func:`typestore`'s, generated into :mod:`engraver_ros.msgtypes`
    (``make msgtypes``), which a process builds in a fraction of the full store's time
    (docs/graph.md, "Start")."""
    from rosbags.typesys.store import Typestore

    from . import msgtypes

    return Typestore(msgtypes)


def typestore_of(msgtype: str) -> Typestore:
    """A type store that defines ``msgtype`` (``pkg/msg/Type``): the graph's if it holds
    it, else the full Jazzy store (the same definition either way)."""
    store = graph_typestore()
    return store if msgtype in store.fielddefs else typestore()


def msgtypes_source(msgtypes: Iterable[str]) -> str:
    """The source of :mod:`engraver_ros.msgtypes`: rosbags' generated code of the Jazzy
    store's definitions of ``msgtypes`` and of every type they hold.

    Raises:
        ValueError: a type is not in the Jazzy store.
    """
    from rosbags.interfaces import Nodetype
    from rosbags.typesys.codegen import generate_python_code

    full = typestore()
    closure: set[str] = set()
    todo = list(msgtypes)
    while todo:
        name = todo.pop()
        if name in closure:
            continue
        if name not in full.fielddefs:
            raise ValueError(f'msgtypes: {name} is not a ROS 2 Jazzy message type')
        closure.add(name)
        for _, field in full.fielddefs[name][1]:
            kind, arg = cast('tuple[Nodetype, Any]', field)
            if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                kind, arg = arg[0]
            if kind == Nodetype.NAME:
                todo.append(arg)
    code = generate_python_code({name: full.fielddefs[name] for name in sorted(closure)})
    return code.replace('"""Message type definitions."""', MSGTYPES_DOC, 1)


#: The generated module's docstring.
MSGTYPES_DOC = '''"""The graph's message types: ROS 2 Jazzy's definitions of the types on its topics
and of every type they hold, in the form of rosbags' own stores (a dataclass per type and
FIELDDEFS), for :func:`engraver_ros.contract.graph_typestore`. Its length is the
generator's: a dataclass a type.

Generated by ``make msgtypes`` (:func:`engraver_ros.contract.msgtypes_source`) from rosbags'
ROS2_JAZZY store; test/test_contract.py checks that it is what the generator writes.
"""'''

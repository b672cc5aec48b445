"""Fault counters and final statuses from /diagnostics, and the warnings of a run's report.

Every node publishes its counters on /diagnostics (``Diagnostics`` in
:mod:`engraver_ros.nodes.diagnostics`). The analysis takes the last status of each node
(by hardware_id) and, of its values, every whole number whose key starts with one of
:data:`FAULT_PREFIXES`: those are the run's fault counters, reported all (zeros too) in
metrics.json's ``faults`` (node -> counter -> value) with their sum ``faults_total``; each
non-zero one is a warning. So a counter a node adds later (``late_*``, ``stale_*``, ...)
is reported without a change here. A node whose last status is WARN, ERROR or STALE is a
warning too, as are rejected messages, commands the plant did not apply and states
without an applied command (:func:`warnings_of`).

:func:`fault_report` gives the same figures and warning lines for a bag, for bringup's
summary.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..bag import BagError, read_messages
from .checks import Rejections
from .commands import CommandAccount

if TYPE_CHECKING:
    from .series import RunData

__all__ = ['FAULT_PREFIXES', 'LEVEL_NAMES', 'fault_counters', 'fault_report', 'is_fault',
           'node_status', 'run_faults', 'warnings_of']

#: Key prefixes of the /diagnostics counters that count faults (the one list; a key
#: that starts with one of them and holds a whole number is a fault counter).
FAULT_PREFIXES: tuple[str, ...] = (
    'dropped_', 'rejected_', 'clamped_', 'zero_', 'braked', 'saturated', 'late_', 'stale_',
    'missing_', 'foreign_', 'discarded_', 'write_errors', 'skipped', 'unanswered_',
    'law_failures', 'liveness_', 'incompatible_',
)
#: diagnostic_msgs/DiagnosticStatus levels by value.
LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: Keys of a status that are not values (added by the reader).
_STATUS_KEYS = ('level', 'message')


def is_fault(key: str) -> bool:
    """Whether a /diagnostics key names a fault counter."""
    return key.startswith(FAULT_PREFIXES)


def _whole(text: str) -> int | None:
    """The whole number a /diagnostics value holds ('3', '3.0000'), else None."""
    try:
        value = float(text)
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value.is_integer() else None


def fault_counters(diagnostics: dict[str, dict[str, str]]) -> dict[str, dict[str, int]]:
    """node -> fault counter -> value, from each node's last status (sorted by node, key)."""
    out: dict[str, dict[str, int]] = {}
    for node in sorted(diagnostics):
        counters = {}
        for key in sorted(diagnostics[node]):
            if key in _STATUS_KEYS or not is_fault(key):
                continue
            value = _whole(diagnostics[node][key])
            if value is not None:
                counters[key] = value
        out[node] = counters
    return out


def node_status(diagnostics: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    """node -> {'level': OK | WARN | ERROR | STALE, 'message': ...} of its last status."""
    out = {}
    for node in sorted(diagnostics):
        values = diagnostics[node]
        raw = values.get('level', '')
        level = LEVEL_NAMES.get(_whole(raw) if raw else -1, raw or '?')  # type: ignore[arg-type]
        out[node] = {'level': level, 'message': values.get('message', '')}
    return out


def warnings_of(faults: dict[str, dict[str, int]], status: dict[str, dict[str, str]],
                rejections: Rejections | None = None,
                commands: CommandAccount | None = None,
                notes: tuple[str, ...] = ()) -> list[str]:
    """The warning lines of a run (each starts with ``WARNING: ``), in report order."""
    lines = [f'WARNING: {n}' for n in notes]
    if rejections is not None:
        for topic, reasons in sorted(rejections.counts.items()):
            for reason, n in sorted(reasons.items()):
                example = rejections.examples.get(topic, {}).get(reason, '')
                lines.append(f'WARNING: {n} message(s) of {topic} rejected ({reason}) and '
                             f'skipped, first: {example}')
    if commands is not None:
        if commands.not_applied_total:
            why = ', '.join(f'{k} {v}' for k, v in sorted(commands.not_applied.items()))
            first = commands.examples[0] if commands.examples else ''
            lines.append(f'WARNING: {commands.not_applied_total} rod_forces/command '
                         f'message(s) not applied by the plant (injected or stale: {why}), '
                         f'first: {first}')
        if commands.states_without_total:
            why = ', '.join(f'{k} {v}' for k, v in sorted(commands.states_without_command.items()))
            lines.append(f'WARNING: {commands.states_without_total} state(s) without an '
                         f'applied command of their previous stamp ({why})')
    for node, counters in faults.items():
        for key, value in counters.items():
            if value:
                lines.append(f'WARNING: {node}: {key} = {value} (/diagnostics, last status)')
    for node, s in status.items():
        if s['level'] != 'OK':
            lines.append(f'WARNING: {node}: last status {s["level"]}: {s["message"]}')
    return lines


def _read_diagnostics(bag: Path) -> dict[str, dict[str, str]]:
    """The last /diagnostics status of each node, read alone (the bag lacks run topics)."""
    out: dict[str, dict[str, str]] = {}
    for _, msg in read_messages(bag, '/diagnostics'):
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            values['level'], values['message'] = str(s.level), s.message
            out[s.hardware_id] = values
    return out


def _report(diagnostics: dict[str, dict[str, str]], rejections: Rejections | None,
            commands: CommandAccount | None, notes: tuple[str, ...]) -> dict[str, Any]:
    faults = fault_counters(diagnostics)
    status = node_status(diagnostics)
    return {
        'faults': faults,
        'faults_total': sum(sum(c.values()) for c in faults.values()),
        'node_status': status,
        'rejected_messages': {} if rejections is None else
        {t: dict(r) for t, r in sorted(rejections.counts.items())},
        'rejected_total': 0 if rejections is None else rejections.total,
        'commands': None if commands is None else commands.as_dict(),
        'warnings': warnings_of(faults, status, rejections, commands, notes),
    }


def run_faults(run: RunData) -> dict[str, Any]:
    """:func:`fault_report` of a run already read (no second pass over the bag)."""
    return _report(run.diagnostics, run.rejections, run.command_account, run.notes)


def fault_report(bag: str | Path) -> dict[str, Any]:
    """The fault figures and warning lines of a bag, as ``engraver analyze`` reports them.

    Args:
        bag: Folder of the bag.

    Returns:
        ``faults`` (node -> fault counter -> value, zeros included), ``faults_total``,
        ``node_status`` (node -> ``level`` OK/WARN/ERROR/STALE, ``message``),
        ``rejected_messages`` (topic -> reason -> count), ``rejected_total``, ``commands``
        (:meth:`CommandAccount.as_dict`, or None when the run could not be read) and
        ``warnings`` (lines starting ``WARNING: ``, to print as they are; empty for a
        clean run). A bag without the run's topics (a run that failed early) gives the
        /diagnostics figures and a warning naming why the rest is missing.

    Raises:
        BagError: The bag cannot be read at all.
    """
    from .series import load_run

    path = Path(bag)
    try:
        run = load_run(path)
    except BagError as err:
        try:
            diagnostics = _read_diagnostics(path)
        except BagError as inner:
            raise BagError(f'{path}: cannot read the faults: {inner}') from err
        return _report(diagnostics, None, None,
                       (f'the run could not be read, only /diagnostics: {err}',))
    return run_faults(run)

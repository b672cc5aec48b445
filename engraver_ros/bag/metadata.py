"""A bag's storages, name and metadata.yaml (provisional while written, final when closed),
and the message definitions every bag embeds."""

from __future__ import annotations

import re
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from rosbags.rosbag2 import StoragePlugin
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from ..contract import typestore
from .errors import BagError

__all__ = ['BAG_VERSION', 'PROVISIONAL_KEY', 'STORAGES', 'bag_name', 'check_bag_dir',
           'read_metadata', 'typestore', 'write_provisional_metadata']

#: Storage plugins a bag may use, by rosbag2's storage identifier.
STORAGES: dict[str, StoragePlugin] = {'mcap': StoragePlugin.MCAP,
                                      'sqlite3': StoragePlugin.SQLITE3}

#: rosbag2 metadata version written (Jazzy's).
BAG_VERSION: Literal[9] = 9

#: custom_data key of the provisional metadata.yaml written when a bag is opened: a bag
#: that still has it was not closed by its writer (see ``engraver bag repair``).
PROVISIONAL_KEY = 'engraver_ros.provisional'
PROVISIONAL_TEXT = 'metadata written at open; the writer did not close this bag'

_UNSAFE = re.compile(r'[^A-Za-z0-9_.-]')


def _safe(text: str) -> str:
    """``text`` with every character outside [A-Za-z0-9_.-] replaced by '_'."""
    return _UNSAFE.sub('_', text)


def bag_name(law: str, scenario: str, when: datetime) -> str:
    """The folder name of a run's bag: ``<UTC time>_<law>_<scenario>``.

    The time is written ``YYYYmmddTHHMMSSZ``; a naive ``when`` is taken as UTC. Characters
    of ``law`` and ``scenario`` outside [A-Za-z0-9_.-] become '_'; an empty part is left
    out with its separator.

    Args:
        law: Control law of the run (for example ``computed_torque``).
        scenario: Scenario of the run (for example ``paper_simulation``).
        when: Start time of the run.

    Returns:
        A name that is safe as one path component.
    """
    utc = when.replace(tzinfo=UTC) if when.tzinfo is None else when.astimezone(UTC)
    parts = [utc.strftime('%Y%m%dT%H%M%SZ'), _safe(law), _safe(scenario)]
    return '_'.join(part for part in parts if part)


def check_bag_dir(path: Path) -> None:
    """Raise BagError unless ``path`` is a folder with a final metadata.yaml.

    A bag whose writer did not close it (killed recorder) has no metadata.yaml or only
    the provisional one: the error says so and names ``engraver bag repair``.
    """
    if not path.exists():
        raise BagError(f'no bag at {path}: the path does not exist')
    if not path.is_dir():
        raise BagError(f'{path} is not a bag: a rosbag2 bag is a folder')
    unfinished = (f'bag {path} was not finalized (its recorder stopped without closing '
                  f'it): `engraver bag repair {path}` rebuilds it')
    if not (path / 'metadata.yaml').is_file():
        if any(path.glob('*.mcap')) or any(path.glob('*.db3')):
            raise BagError(unfinished)
        raise BagError(f'{path} is not a bag: it has no metadata.yaml')
    try:  # parsed only if it names the marker at all: a whole parse costs tens of ms
        text = (path / 'metadata.yaml').read_text(encoding='utf-8', errors='replace')
    except OSError as err:
        raise BagError(f'{path} is not a bag: unreadable metadata.yaml ({err})') from err
    if PROVISIONAL_KEY in text and PROVISIONAL_KEY in (
            read_metadata(path).get('custom_data') or {}):
        raise BagError(unfinished)


def write_provisional_metadata(path: Path, storage: str, file_name: str,
                               custom_data: Mapping[str, str]) -> None:
    """Write the metadata.yaml of a bag being written: its custom_data, no topics yet.

    It carries PROVISIONAL_KEY in custom_data, so readers refuse the bag as unfinished
    until the writer's close() replaces the file, and a repair recovers the custom_data.

    Raises:
        OSError: The file cannot be written.
    """
    info = {'version': BAG_VERSION, 'storage_identifier': storage,
            'relative_file_paths': [file_name], 'duration': {'nanoseconds': 0},
            'starting_time': {'nanoseconds_since_epoch': 0}, 'message_count': 0,
            'topics_with_message_count': [], 'compression_format': '',
            'compression_mode': '', 'files': [],
            'custom_data': {**custom_data, PROVISIONAL_KEY: PROVISIONAL_TEXT},
            'ros_distro': 'rosbags'}
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    tmp = path / 'metadata.yaml.tmp'
    with tmp.open('w', encoding='utf-8') as stream:
        yaml.dump({'rosbag2_bagfile_information': info}, stream)
    tmp.replace(path / 'metadata.yaml')


def read_metadata(path: Path) -> dict[str, Any]:
    """The rosbag2_bagfile_information mapping of the bag at ``path``."""
    try:
        data = YAML(typ='safe').load((path / 'metadata.yaml').read_text(encoding='utf-8'))
        info = data['rosbag2_bagfile_information']
    except (OSError, YAMLError, KeyError, TypeError) as err:
        raise BagError(f'{path} is not a bag: unreadable metadata.yaml ({err})') from err
    if not isinstance(info, dict):
        raise BagError(f'{path} is not a bag: unreadable metadata.yaml')
    return info

"""Where the package's installed configuration files are."""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ['config_dir', 'config_file', 'program_file']

PACKAGE = 'engraver_ros'


def config_dir() -> Path:
    """The folder holding machine.yaml and the law and scenario files.

    Looked up in order: $ENGRAVER_CONFIG_DIR; the ament index (AMENT_PREFIX_PATH); this
    interpreter's prefix (a pip install: <prefix>/share/engraver_ros/config); the source
    tree (a checkout).

    Raises:
        FileNotFoundError: none of them holds machine.yaml.
    """
    candidates: list[Path] = []
    if os.environ.get('ENGRAVER_CONFIG_DIR'):
        candidates.append(Path(os.environ['ENGRAVER_CONFIG_DIR']))
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / PACKAGE / 'config')
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    candidates.append(Path(__file__).resolve().parent.parent / 'config')
    for folder in candidates:
        if (folder / 'machine.yaml').is_file():
            return folder
    raise FileNotFoundError('engraver_ros config folder not found; looked in: '
                            + ', '.join(str(c) for c in candidates))


def config_file(name: str) -> Path:
    """A file of the config folder, or ``name`` itself when it is a path that exists.

    Raises:
        FileNotFoundError: neither exists.
    """
    given = Path(name)
    if given.is_file():
        return given
    candidate = config_dir() / name
    if candidate.is_file():
        return candidate
    with_ext = config_dir() / f'{name}.yaml'
    if with_ext.is_file():
        return with_ext
    raise FileNotFoundError(f'no such parameter file: {name} (nor {candidate})')


def program_file(name: str) -> Path:
    """A part program: ``name`` when it is a file, else ``config/programs/<name>`` (with
    ``.ngc`` added when it has no suffix).

    Raises:
        FileNotFoundError: neither exists (the message names both).
    """
    given = Path(name)
    if given.is_file():
        return given
    folder = config_dir() / 'programs'
    for candidate in (folder / name, folder / f'{name}.ngc'):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f'no such program: {name} (nor {folder / name})')

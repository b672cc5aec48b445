"""The ROS domain of a bringup: one of its own on this machine, held by a file lock."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .errors import BringupError

__all__ = ['AUTO_DOMAINS', 'DomainLock']

#: ROS domains bringup picks from when ROS_DOMAIN_ID is not set: above the test helpers'
#: range (1..200), within what Fast DDS's default port mapping allows (<= 232).
AUTO_DOMAINS = range(201, 233)


class DomainLock:
    """A ROS domain held by one bringup of this machine (an flock'ed file per domain).

    Two bringups started at once on one machine pick different domains, so neither
    hears the other's graph. The lock goes with the process (also when it is killed).
    """

    def __init__(self, domain: int, handle: Any | None) -> None:
        self.domain = domain
        self._handle = handle

    @classmethod
    def acquire(cls, env: dict[str, str]) -> DomainLock:
        """The domain of ``env['ROS_DOMAIN_ID']`` when set, else the first free one.

        Raises:
            BringupError: ROS_DOMAIN_ID is not an integer in 0..232, or every automatic
                domain is held by another bringup.
        """
        given = env.get('ROS_DOMAIN_ID', '').strip()
        if given:
            try:
                domain = int(given)
            except ValueError:
                domain = -1
            if not 0 <= domain <= 232:
                raise BringupError(f'ROS_DOMAIN_ID must be an integer 0..232, got {given!r}')
            return cls(domain, None)
        lock = cls.first_free(AUTO_DOMAINS)
        if lock is None:
            raise BringupError(f'every ROS domain {AUTO_DOMAINS.start}..'
                               f'{AUTO_DOMAINS.stop - 1} is held by another engraver bringup '
                               'on this machine; set ROS_DOMAIN_ID to choose one')
        return lock

    @classmethod
    def first_free(cls, domains: Iterable[int]) -> DomainLock | None:
        """Lock the first of ``domains`` no other process of this user holds (None: all held)."""
        import fcntl

        folder = Path(tempfile.gettempdir()) / f'engraver_ros_domains_{os.getuid()}'
        folder.mkdir(parents=True, exist_ok=True)
        for domain in domains:
            handle = open(folder / f'{domain}.lock', 'w')  # held while the graph runs
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            return cls(domain, handle)
        return None

    def release(self) -> None:
        """Let another bringup take the domain."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

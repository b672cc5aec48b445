"""The DDS settings every process of the graph runs with, unless the user sets them."""

from __future__ import annotations

import os
from collections.abc import Mapping

from ..paths import config_file

#: Fast DDS transports of the graph (unless the user sets them): UDP on loopback, not shared
#: memory, whose watchdog can stall a starved reader's traffic for good (docs/graph.md,
#: "Transport", has the case and the speed measured).
TRANSPORT_ENV = 'FASTDDS_BUILTIN_TRANSPORTS'
#: sockets_size: the UDP sockets' buffers (within the kernel's net.core.rmem_max), so that
#: a recorder starved of CPU finds more of its datagrams waiting rather than dropped (the
#: kernel's default, 208 KiB, holds tens of milliseconds of the graph's traffic).
DEFAULT_TRANSPORT = 'UDPv4?sockets_size=4MB'

#: Fast DDS's XML profile file (2.x's name of the variable): config/fastdds_profile.xml,
#: a reliable writer's heartbeat every 0.1 s instead of 3 s, so that a stopping node's
#: wait for its readers' acknowledgements ends in a tenth of a second.
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
PROFILE_FILE = 'fastdds_profile.xml'

#: rmw_fastrtps' publication mode: Fast DDS's asynchronous publication adds a thread hop
#: per message, and in lockstep the loop is latency-bound.
PUBLICATION_MODE_ENV = 'RMW_FASTRTPS_PUBLICATION_MODE'


def graph_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with the graph's DDS defaults
    for what it does not set: UDP transport, the profile file, synchronous publication."""
    env = dict(os.environ if base is None else base)
    env.setdefault(PUBLICATION_MODE_ENV, 'SYNCHRONOUS')
    env.setdefault(TRANSPORT_ENV, DEFAULT_TRANSPORT)
    env.setdefault(PROFILES_ENV, str(config_file(PROFILE_FILE)))
    return env

"""rosbag2 bags of a run, without rclpy: naming, writing raw CDR bytes, reading, repair.

- ``errors``: BagError.
- ``metadata``: the storages, a bag's folder name, its metadata.yaml (provisional while
  written), the message definitions every bag embeds (``typestore``).
- ``writer``: BagWriter (the recorder's side).
- ``reader``: read_summary, read_messages.
- ``repair``: ``engraver bag repair`` (a bag its recorder did not finish).
"""

from .errors import BagError
from .metadata import (
    BAG_VERSION,
    PROVISIONAL_KEY,
    STORAGES,
    bag_name,
    check_bag_dir,
    read_metadata,
    typestore,
    write_provisional_metadata,
)
from .reader import BagSummary, read_messages, read_summary
from .repair import RepairError, RepairResult, repair_bag
from .writer import BagWriter

__all__ = [
    'BAG_VERSION',
    'PROVISIONAL_KEY',
    'STORAGES',
    'BagError',
    'BagSummary',
    'BagWriter',
    'RepairError',
    'RepairResult',
    'bag_name',
    'check_bag_dir',
    'read_messages',
    'read_metadata',
    'read_summary',
    'repair_bag',
    'typestore',
    'write_provisional_metadata',
]

"""rosbag2 (Jazzy, MCAP) bags: write, read (also damaged ones), recover.

ROS-free except for :func:`deserialize` (rclpy.serialization) and the installed interface
packages whose ``.msg``/``.json`` files give the schemas and type hashes.
"""

from .bag_types import FileInfo, RawMessage, TopicInfo
from .cdr import SignalBlockInfo, deserialize, serialize, signal_block_info
from .errors import BagError, BagWarning
from .metadata import qos_to_dict
from .reader import BagReader
from .recover import RecoveryReport, recover
from .schema import message_definition, type_hash
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagReader",
    "BagWarning",
    "BagWriter",
    "FileInfo",
    "RawMessage",
    "RecoveryReport",
    "SignalBlockInfo",
    "TopicInfo",
    "deserialize",
    "message_definition",
    "qos_to_dict",
    "recover",
    "serialize",
    "signal_block_info",
    "type_hash",
]

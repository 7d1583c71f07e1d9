"""rosbag2 bags with MCAP storage, written from serialized messages (SPEC §4 decision 4).

ROS-side (uses rclpy's QoS types and the ament index) but not a node: the analyzer node
feeds it the CDR bytes its raw subscriptions receive, and offline tools read bags back.
"""

from __future__ import annotations

from mbc_daq.bag.errors import (
    BagClosedError,
    BagError,
    BagExistsError,
    BagFormatError,
    DuplicateTopicError,
    IncompleteBagError,
    InvalidQosError,
    InvalidTimestampError,
    InvalidTopicError,
    InvalidTypeNameError,
    MessageDefinitionNotFoundError,
    TypeHashError,
    UnknownTopicError,
)
from mbc_daq.bag.metadata import BagMetadata, FileInfo, TopicInfo, is_bag_dir, is_bag_file
from mbc_daq.bag.qos import QosDescription, QosLike
from mbc_daq.bag.reader import (
    BagMessage,
    Completeness,
    FixedSizeMessages,
    bag_is_complete,
    check_bag,
    iter_bag_messages,
    read_bag_metadata,
    read_fixed_size_messages,
)
from mbc_daq.bag.schema import MessageDefinition, MessageDefinitionSource, ros_type_name
from mbc_daq.bag.writer import Rosbag2McapWriter

__all__ = [
    "BagClosedError",
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagMessage",
    "BagMetadata",
    "Completeness",
    "DuplicateTopicError",
    "FileInfo",
    "FixedSizeMessages",
    "IncompleteBagError",
    "InvalidQosError",
    "InvalidTimestampError",
    "InvalidTopicError",
    "InvalidTypeNameError",
    "MessageDefinition",
    "MessageDefinitionNotFoundError",
    "MessageDefinitionSource",
    "QosDescription",
    "QosLike",
    "Rosbag2McapWriter",
    "TopicInfo",
    "TypeHashError",
    "UnknownTopicError",
    "bag_is_complete",
    "check_bag",
    "is_bag_dir",
    "is_bag_file",
    "iter_bag_messages",
    "read_bag_metadata",
    "read_fixed_size_messages",
    "ros_type_name",
]

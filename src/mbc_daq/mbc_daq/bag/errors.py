"""Exceptions of the rosbag2/MCAP bag library, one per thing a caller can fix."""

from __future__ import annotations


class BagError(Exception):
    """Base class of every error raised by :mod:`mbc_daq.bag`."""


class BagExistsError(BagError, FileExistsError):
    """The bag directory already holds files and overwriting was not requested."""


class BagClosedError(BagError):
    """A write or a topic was given to a writer that is already closed or aborted."""


class InvalidTopicError(BagError, ValueError):
    """A topic name is not a valid fully qualified ROS 2 topic name."""


class DuplicateTopicError(BagError, ValueError):
    """add_topic was called twice for the same topic name."""


class UnknownTopicError(BagError, KeyError):
    """write was called for a topic that add_topic never declared."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0]) if self.args else ""


class InvalidTypeNameError(BagError, ValueError):
    """A message type name is not of the form ``pkg/msg/Type`` (or ``pkg/Type``)."""


class MessageDefinitionNotFoundError(BagError, LookupError):
    """No interface file for a message type was found through the ament index."""


class TypeHashError(BagError, LookupError):
    """The RIHS01 type hash of a message type could not be found or computed."""


class InvalidQosError(BagError, ValueError):
    """A QoS description has an unknown policy value or a negative duration/depth."""


class InvalidTimestampError(BagError, ValueError):
    """A log or publish time is not an integer nanosecond count in [0, 2**63 - 1]."""


class IncompleteBagError(BagError):
    """A bag has no (valid) metadata.yaml or MCAP footer: its writer did not close it."""


class BagFormatError(BagError, ValueError):
    """A bag's metadata.yaml or MCAP file does not have the expected structure."""

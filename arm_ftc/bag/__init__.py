"""rosbag2-compatible (ROS 2 Jazzy, MCAP storage) bag writing, reading and recovery.

* :class:`BagWriter` -- write ``<dir>/<name>_0.mcap`` + ``metadata.yaml`` like ``ros2 bag record``;
* :func:`read_bag`, :func:`read_raw`, :func:`bag_metadata`, :func:`read_topic_arrays` -- read;
* :func:`recover` -- turn the file of a killed recorder into a valid bag;
* :mod:`.cdr` -- exact CDR bytes for tests and tools; :mod:`.definitions` -- schema texts.

Only numpy, PyYAML, mcap and lz4 are needed; rclpy is imported lazily by :func:`read_bag`
and by :func:`arm_ftc.bag.cdr.serialize` (message classes).
"""

from .definitions import message_definition, type_description_hash
from .reader import (
    bag_metadata,
    bag_metadata_records,
    bag_topics,
    BagMessage,
    RawMessage,
    read_bag,
    read_raw,
    read_topic_arrays,
    TopicArrays,
)
from .recover import recover, RecoveryResult
from .writer import BagWriter

__all__ = [
    'BagWriter',
    'BagMessage',
    'RawMessage',
    'TopicArrays',
    'RecoveryResult',
    'bag_metadata',
    'bag_metadata_records',
    'bag_topics',
    'message_definition',
    'read_bag',
    'read_raw',
    'read_topic_arrays',
    'recover',
    'type_description_hash',
]

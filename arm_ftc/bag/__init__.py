"""rosbag2 bags (ROS 2 Jazzy, MCAP storage), written and read through the mcap library.

BagWriter and BackgroundBagWriter write; read_raw, read_bag, read_arrays, read_topic_arrays,
bag_metadata and bag_topics read, checking every CRC; recover rewrites what is intact in a
damaged or unfinished bag. What the library does not do is here: the rosbag2 layout
(metadata.yaml, schemas, QoS profiles), the CRCs of metadata records, the channel catalog that
keeps a bag readable without its first chunk, and recovery.
"""
from .definitions import message_definition, type_description_hash
from .reader import (
    bag_files,
    bag_metadata,
    bag_metadata_records,
    bag_topics,
    BagError,
    BagMessage,
    RawMessage,
    read_arrays,
    read_bag,
    read_raw,
    read_topic_arrays,
    TopicArrays,
)
from .recover import recover, RecoveryResult
from .writer import BackgroundBagWriter, BagWriteError, BagWriter, CONFIG_RECORD

__all__ = [
    'BackgroundBagWriter', 'BagError', 'BagMessage', 'BagWriteError', 'BagWriter',
    'CONFIG_RECORD', 'RawMessage', 'RecoveryResult', 'TopicArrays', 'bag_files', 'bag_metadata',
    'bag_metadata_records', 'bag_topics', 'message_definition', 'read_arrays', 'read_bag',
    'read_raw', 'read_topic_arrays', 'recover', 'type_description_hash',
]

"""
rosbag2 bags (ROS 2 Jazzy, MCAP storage), written and read through the mcap library.

Here is what the library does not do: the rosbag2 layout (metadata.yaml, schemas, QoS
profiles), the CRCs of metadata records, the catalog that keeps a bag readable without its
first chunk, the config record, and recovery.
"""
from .reader import (bag_files, bag_metadata, bag_topics, BagError, BagMessage, RawMessage,
                     read_bag, read_payloads, read_raw)
from .recover import recover, RecoveryResult
from .rosbag2 import message_definition, type_description_hash
from .writer import BagWriter, CONFIG_RECORD

__all__ = ['BagError', 'BagMessage', 'BagWriter', 'CONFIG_RECORD', 'RawMessage', 'RecoveryResult',
           'bag_files', 'bag_metadata', 'bag_topics', 'message_definition', 'read_bag',
           'read_payloads', 'read_raw', 'recover', 'type_description_hash']

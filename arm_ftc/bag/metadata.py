"""rosbag2 (Jazzy) bag metadata, version 9: QoS profiles, BagMetadata, metadata record CRCs.

Fields, order and QoS policy names follow rosbag2_storage's yaml.hpp and qos.cpp (version 9:
offered_qos_profiles is a YAML sequence, with rmw's policy names). PyYAML writes the text; rosbag2
(yaml-cpp) and rosbags read it.
"""
from collections.abc import Mapping
import zlib

from mcap.data_stream import RecordBuilder
from mcap.records import Metadata
import yaml

INT64_MAX = 2**63 - 1  # rosbag2's starting time before the first message
CRC_KEY = 'arm_ftc.crc32'  # in each metadata record the writer adds: metadata_crc of the rest
_POLICIES = {  # by rmw's enum value, as rmw_qos_*_policy_to_str names them
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', None, 'manual_by_topic', 'unknown',
                   'best_available')}
_DEFAULT_QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',  # rmw's default
                'durability': 'volatile', 'deadline': 0, 'lifespan': 0,
                'liveliness': 'system_default', 'liveliness_lease_duration': 0,
                'avoid_ros_namespace_conventions': False}


def qos_to_dict(qos):
    """Return one QoS profile (a dict in rosbag2's form, or an rclpy QoSProfile) as rosbag2's."""
    given = qos if isinstance(qos, Mapping) else {key: getattr(qos, key) for key in _DEFAULT_QOS}
    profile = {}
    for key, default in _DEFAULT_QOS.items():
        value = given.get(key, default)
        if key in _POLICIES:
            names = _POLICIES[key]
            if not isinstance(value, str):
                number = int(getattr(value, 'value', value))
                value = names[number] if 0 <= number < len(names) else None
            if value is None or value.lower() not in names:
                raise ValueError(f'unknown {key} policy {given.get(key)!r}')
            value = value.lower()
        elif key == 'depth':
            value = int(value)
        elif key == 'avoid_ros_namespace_conventions':
            value = bool(value)
        else:  # a duration: {sec, nsec}, an rclpy Duration, or nanoseconds
            if isinstance(value, Mapping):
                value = value.get('sec', 0) * 1_000_000_000 + value.get('nsec', 0)
            sec, nsec = divmod(int(getattr(value, 'nanoseconds', value)), 1_000_000_000)
            value = {'sec': sec, 'nsec': nsec}
        profile[key] = value
    return profile


def qos_profiles(profiles):
    """Return None, one profile or an iterable of them as a list of rosbag2 profiles."""
    if profiles is None:
        return []
    if isinstance(profiles, Mapping) or hasattr(profiles, 'reliability'):
        profiles = [profiles]
    return [qos_to_dict(profile) for profile in profiles]


def parse_qos_profiles(text):
    """Return the profiles of an offered_qos_profiles channel metadata string."""
    return [qos_to_dict(profile) for profile in (yaml.safe_load(text) if text else None) or []]


def dump(node):
    """Return `node` as YAML, block style, keys in the order given."""
    return yaml.safe_dump(node, sort_keys=False, allow_unicode=True, width=1 << 16)


def bag_metadata_node(file_name, topics, starting_time_ns, duration_ns, custom_data, ros_distro):
    """Return the BagMetadata of a one-file MCAP bag; `topics`: TopicMetadata + message_count."""
    count = sum(topic['message_count'] for topic in topics)

    def times():
        return {'starting_time': {'nanoseconds_since_epoch': starting_time_ns},
                'duration': {'nanoseconds': duration_ns}}
    return {
        'version': 9, 'storage_identifier': 'mcap', 'duration': times()['duration'],
        'starting_time': times()['starting_time'], 'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {key: value for key, value in topic.items()
                                if key != 'message_count'},
             'message_count': topic['message_count']} for topic in topics],
        'compression_format': '', 'compression_mode': '',  # chunk compression is the storage's
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, **times(), 'message_count': count}],
        'custom_data': dict(custom_data), 'ros_distro': ros_distro}


def metadata_crc(name, data):
    """Return the CRC32 (8 hex digits) of the MCAP Metadata record `name` holding `data`."""
    builder = RecordBuilder()
    Metadata(name=name, metadata=dict(data)).write(builder)
    return f'{zlib.crc32(builder.end()):08x}'

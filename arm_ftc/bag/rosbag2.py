"""
The rosbag2 (Jazzy) layout: message definitions, QoS profiles, BagMetadata version 9.

A definition is LocalMessageDefinitionSource's text: the type's .msg file, then for each
dependency not seen before (depth first, sorted within a file) a line of 80 '=', 'MSG: <type as
written>' and its text; the RIHS01 type hash is rosidl's <Type>.json. Metadata fields, their
order and the QoS policy names follow rosbag2_storage's yaml.hpp and qos.cpp; PyYAML writes the
text, which rosbag2 (yaml-cpp) and rosbags read.
"""
from collections.abc import Mapping
import functools
import json
import os
from pathlib import Path
import re
import sys
import zlib

from mcap.data_stream import RecordBuilder
from mcap.records import Metadata
import yaml

INT64_MAX = 2**63 - 1  # rosbag2's starting time before the first message
CRC_KEY = 'arm_ftc.crc32'  # in each metadata record the writer adds: metadata_crc of the rest
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')  # rosbag2's regex
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string'}
_TYPE_NAME = re.compile(r'([a-zA-Z]\w*)/(?:([a-zA-Z]\w*)/)?([a-zA-Z]\w*)')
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


def normalize_type_name(type_name):
    """Return 'pkg/msg/Type' for 'pkg/Type' or 'pkg/msg/Type'."""
    match = _TYPE_NAME.fullmatch(type_name)
    if not match:
        raise ValueError(f'not a ROS type name: {type_name!r}')
    package, namespace, name = match.groups()
    return f"{package}/{namespace or 'msg'}/{name}"


@functools.lru_cache(maxsize=None)
def _shares(package):
    """Return the share directories that may hold `package`, best first."""
    prefixes = [Path(p) for p in (*os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep),
                                  sys.prefix, sys.base_prefix) if p]  # the ament and venv prefixes
    shares = [prefix / 'share' / package for prefix in prefixes]
    return [share for i, share in enumerate(shares) if share not in shares[:i] and share.is_dir()]


# Interfaces the bags carry whose package has no wheel here: the .msg text, as ROS ships it.
EMBEDDED_DEFINITIONS = {
    'tf2_msgs/msg/TFMessage': 'geometry_msgs/TransformStamped[] transforms\n',
}


def _interface_text(name):
    if name in EMBEDDED_DEFINITIONS:
        return EMBEDDED_DEFINITIONS[name]
    return _interface_file(name, '.msg').read_bytes().decode('utf-8')


def _interface_file(type_name, suffix):
    package, namespace, name = normalize_type_name(type_name).split('/')
    for share in _shares(package):
        if (share / namespace / f'{name}{suffix}').is_file():
            return share / namespace / f'{name}{suffix}'
    raise FileNotFoundError(f'no {package}/{namespace}/{name}{suffix} in any share directory')


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """Return the ros2msg definition of `type_name` with its dependencies (cached)."""
    seen = set()

    def text_of(name, depth):
        if depth == 0:  # rosbag2's limit: 50 levels
            raise RecursionError(f'the definition of {type_name} nests too deep')
        text = _interface_text(normalize_type_name(name))
        package = name.split('/')[0]
        for dep in sorted({t if '/' in t else f'{package}/{t}'
                           for t in _FIELD_TYPE.findall(text) if t not in _PRIMITIVES}):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{'=' * 80}\nMSG: {dep}\n" + text_of(dep, depth - 1)
        return text

    return text_of(normalize_type_name(type_name), 50)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name):
    """Return the RIHS01 type hash of `type_name`, or None without its type description."""
    full = normalize_type_name(type_name)
    try:
        description = json.loads(_interface_file(full, '.json').read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return next((entry.get('hash_string') for entry in description.get('type_hashes', [])
                 if entry.get('type_name') == full), None)


def qos_to_dict(qos):
    """Return a QoS profile (a dict in rosbag2's form, or an rclpy QoSProfile) as rosbag2's."""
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
        elif key in ('depth', 'avoid_ros_namespace_conventions'):
            value = type(default)(value)
        else:  # a duration: {sec, nsec}, an rclpy Duration, or nanoseconds
            if isinstance(value, Mapping):
                value = value.get('sec', 0) * 1_000_000_000 + value.get('nsec', 0)
            sec, nsec = divmod(int(getattr(value, 'nanoseconds', value)), 1_000_000_000)
            value = {'sec': sec, 'nsec': nsec}
        profile[key] = value
    return profile


def qos_profiles(profiles):
    """Return None, one profile or an iterable of them as a list of rosbag2 profiles."""
    single = isinstance(profiles, Mapping) or hasattr(profiles, 'reliability')
    return [qos_to_dict(profile) for profile in ([profiles] if single else profiles or [])]


def parse_qos_profiles(text):
    """Return the profiles of an offered_qos_profiles channel metadata string."""
    return [qos_to_dict(profile) for profile in (yaml.safe_load(text) if text else None) or []]


def dump(node):
    """Return `node` as YAML, block style, keys in the order given."""
    return yaml.safe_dump(node, sort_keys=False, allow_unicode=True, width=1 << 16)


def bag_metadata_node(file_name, topics, starting_time_ns, duration_ns, custom_data, ros_distro):
    """Return the BagMetadata of a one-file MCAP bag; `topics`: TopicMetadata + message_count."""
    count = sum(topic['message_count'] for topic in topics)
    start = {'nanoseconds_since_epoch': starting_time_ns}
    return {
        'version': 9, 'storage_identifier': 'mcap', 'duration': {'nanoseconds': duration_ns},
        'starting_time': start, 'message_count': count,
        'topics_with_message_count': [{'topic_metadata': {
            key: value for key, value in topic.items() if key != 'message_count'},
            'message_count': topic['message_count']} for topic in topics],
        'compression_format': '', 'compression_mode': '',  # chunk compression is the storage's
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': dict(start),
                   'duration': {'nanoseconds': duration_ns}, 'message_count': count}],
        'custom_data': dict(custom_data), 'ros_distro': ros_distro}


def metadata_crc(name, data):
    """Return the CRC32 (8 hex digits) of the MCAP Metadata record `name` holding `data`."""
    builder = RecordBuilder()
    Metadata(name=name, metadata=dict(data)).write(builder)
    return f'{zlib.crc32(builder.end()):08x}'

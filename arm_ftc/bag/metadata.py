"""rosbag2 (Jazzy) bag metadata: QoS serialisation, ``metadata.yaml`` and its YAML dialect.

Format sources (ros2/rosbag2, the metadata version 9 code that Jazzy 0.26.x ships):

* ``rosbag2_storage/include/rosbag2_storage/yaml.hpp`` -- ``convert<BagMetadata>::encode``
  writes, in this order, ``version, storage_identifier, duration{nanoseconds},
  starting_time{nanoseconds_since_epoch}, message_count, topics_with_message_count,
  compression_format, compression_mode, relative_file_paths, files, custom_data, ros_distro``;
  ``TopicInformation`` is ``{topic_metadata, message_count}`` and ``TopicMetadata`` is
  ``{name, type, serialization_format, offered_qos_profiles, type_description_hash}``; from
  version 9 on ``offered_qos_profiles`` is a YAML *sequence* (before: a YAML string);
  ``FileInformation`` is ``{path, starting_time, duration, message_count}``.
* ``rosbag2_storage/src/rosbag2_storage/qos.cpp`` -- ``convert<rclcpp::QoS>::encode``: keys
  ``history, depth, reliability, durability, deadline{sec,nsec}, lifespan{sec,nsec},
  liveliness, liveliness_lease_duration{sec,nsec}, avoid_ros_namespace_conventions``; for
  version >= 9 the policies are the ``rmw_qos_*_policy_to_str`` names (``keep_last``,
  ``reliable``, ``volatile``, ``automatic``, ``system_default``, ...).
  ``serialize_rclcpp_qos_vector`` = ``YAML::Dump`` of that sequence: this string is the MCAP
  channel metadata ``offered_qos_profiles``.
* ``rosbag2_storage/src/rosbag2_storage/metadata_io.cpp`` -- ``metadata.yaml`` is the node
  ``{rosbag2_bagfile_information: <BagMetadata>}`` streamed by yaml-cpp (block style, 2-space
  indent, sequences indented under their key, ``""`` for empty strings, ``[]`` for empty
  sequences, ``~`` for the empty ``custom_data`` map, no final newline).
* ``rosbag2_cpp/src/rosbag2_cpp/writers/sequential_writer.cpp`` -- ``init_metadata`` starts
  with ``starting_time = nanoseconds::max()`` and ``duration = 0``; each write does
  ``starting_time = min(starting_time, t)`` and ``duration = max(duration, t - starting_time)``
  (the same per file); ``relative_file_paths`` / ``files[].path`` are bare file names.

:func:`dump_yaml` reproduces yaml-cpp's emitter for the node shapes used here, so the text is
what rosbag2 itself would write for the same content.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Mapping, Sequence, Union

import yaml

__all__ = [
    'METADATA_VERSION',
    'INT64_MAX',
    'QosLike',
    'qos_to_dict',
    'qos_profiles_to_list',
    'serialize_qos_profiles',
    'parse_qos_profiles',
    'BagInfo',
    'TopicInfo',
    'dump_yaml',
    'read_metadata_yaml',
]

METADATA_VERSION = 9  # rosbag2_storage::BagMetadata::version on Jazzy
INT64_MAX = 2**63 - 1  # std::chrono::nanoseconds::max(), rosbag2's "no message yet" start

_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
# rmw: 2 was MANUAL_BY_NODE (deprecated, no string); 3 manual_by_topic; 4 unknown.
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
               5: 'best_available'}

# rmw_qos_profile_default
_DEFAULT_QOS: Dict[str, Any] = {
    'history': 'keep_last',
    'depth': 10,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': {'sec': 0, 'nsec': 0},
    'lifespan': {'sec': 0, 'nsec': 0},
    'liveliness': 'system_default',
    'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
    'avoid_ros_namespace_conventions': False,
}

QosLike = Union[Mapping[str, Any], Any]  # a dict in rosbag2's shape, or an rclpy QoSProfile


def _policy(value: Any, names: Mapping[int, str], what: str) -> str:
    if isinstance(value, str):
        v = value.lower()
        if v not in names.values():
            raise ValueError(f'unknown {what} policy {value!r}')
        return v
    iv = int(getattr(value, 'value', value))
    if iv not in names:
        raise ValueError(f'unknown {what} policy {value!r}')
    return names[iv]


def _rmw_time(value: Any) -> Dict[str, int]:
    """rmw_time_t {sec, nsec} from a dict, an rclpy Duration, or integer nanoseconds."""
    if isinstance(value, Mapping):
        return {'sec': int(value.get('sec', 0)), 'nsec': int(value.get('nsec', 0))}
    ns = int(getattr(value, 'nanoseconds', value))
    sec, nsec = divmod(ns, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_to_dict(qos: QosLike) -> Dict[str, Any]:
    """One offered QoS profile in rosbag2 v9 form (key order as rosbag2 writes it)."""
    if isinstance(qos, Mapping):
        src = dict(_DEFAULT_QOS)
        src.update(qos)
    else:  # rclpy.qos.QoSProfile (or anything with the same attributes)
        src = {
            'history': qos.history,
            'depth': qos.depth,
            'reliability': qos.reliability,
            'durability': qos.durability,
            'deadline': qos.deadline,
            'lifespan': qos.lifespan,
            'liveliness': qos.liveliness,
            'liveliness_lease_duration': qos.liveliness_lease_duration,
            'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
        }
    return {
        'history': _policy(src['history'], _HISTORY, 'history'),
        'depth': int(src['depth']),
        'reliability': _policy(src['reliability'], _RELIABILITY, 'reliability'),
        'durability': _policy(src['durability'], _DURABILITY, 'durability'),
        'deadline': _rmw_time(src['deadline']),
        'lifespan': _rmw_time(src['lifespan']),
        'liveliness': _policy(src['liveliness'], _LIVELINESS, 'liveliness'),
        'liveliness_lease_duration': _rmw_time(src['liveliness_lease_duration']),
        'avoid_ros_namespace_conventions': bool(src['avoid_ros_namespace_conventions']),
    }


def qos_profiles_to_list(
    profiles: Union[None, QosLike, Iterable[QosLike]]) -> List[Dict[str, Any]]:
    """None, one profile, or an iterable of profiles -> list of rosbag2 v9 dicts."""
    if profiles is None:
        return []
    if isinstance(profiles, Mapping) or hasattr(profiles, 'reliability'):
        return [qos_to_dict(profiles)]
    return [qos_to_dict(p) for p in profiles]


def serialize_qos_profiles(profiles: Sequence[Mapping[str, Any]]) -> str:
    """``rosbag2_storage::serialize_rclcpp_qos_vector``: the MCAP channel metadata string."""
    return dump_yaml(list(profiles))


def parse_qos_profiles(text: str) -> List[Dict[str, Any]]:
    """Inverse of :func:`serialize_qos_profiles` (also accepts rosbag2's older integer form)."""
    if not text:
        return []
    data = yaml.safe_load(text)
    if not data:
        return []
    return [qos_to_dict(p) for p in data]


# ----------------------------------------------------------------------------- bag metadata


@dataclass
class TopicInfo:
    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: List[Dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0

    def to_node(self) -> Dict[str, Any]:
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.type,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': list(self.offered_qos_profiles),
                'type_description_hash': self.type_description_hash,
            },
            'message_count': self.message_count,
        }


@dataclass
class BagInfo:
    """The content of ``rosbag2_storage::BagMetadata`` for a single-file MCAP bag."""

    relative_file_path: str
    topics: List[TopicInfo] = field(default_factory=list)
    starting_time_ns: int = INT64_MAX
    duration_ns: int = 0
    message_count: int = 0
    custom_data: Dict[str, str] = field(default_factory=dict)
    ros_distro: str = 'jazzy'
    storage_identifier: str = 'mcap'
    compression_format: str = ''
    compression_mode: str = ''
    version: int = METADATA_VERSION

    def to_node(self) -> Dict[str, Any]:
        return {
            'version': self.version,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': self.duration_ns},
            'starting_time': {'nanoseconds_since_epoch': self.starting_time_ns},
            'message_count': self.message_count,
            'topics_with_message_count': [t.to_node() for t in self.topics],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': [self.relative_file_path],
            'files': [{
                'path': self.relative_file_path,
                'starting_time': {'nanoseconds_since_epoch': self.starting_time_ns},
                'duration': {'nanoseconds': self.duration_ns},
                'message_count': self.message_count,
            }],
            # yaml-cpp: an empty unordered_map encodes as a null node ("~").
            'custom_data': dict(self.custom_data) if self.custom_data else None,
            'ros_distro': self.ros_distro,
        }

    def serialized_metadata(self) -> str:
        """``YAML::Dump(convert<BagMetadata>::encode(m))``: the MCAP "rosbag2" record value."""
        return dump_yaml(self.to_node())

    def metadata_yaml(self) -> str:
        """The text of ``metadata.yaml``."""
        return dump_yaml({'rosbag2_bagfile_information': self.to_node()})


def read_metadata_yaml(path) -> Dict[str, Any]:
    """Parse a ``metadata.yaml``; returns the ``rosbag2_bagfile_information`` mapping."""
    with open(path, 'r', encoding='utf-8') as f:
        data = yaml.safe_load(f)
    return data['rosbag2_bagfile_information']


# ------------------------------------------------------------------ yaml-cpp compatible emitter

_NULL_WORDS = {'~', 'null', 'Null', 'NULL'}
_BAD_FIRST = set(",[]{}#&*!|>'\"%@`")


def _plain_ok(s: str) -> bool:
    """yaml-cpp's IsValidPlainScalar for block context (close approximation)."""
    if not s or s in _NULL_WORDS:
        return False
    c0 = s[0]
    if c0 in ' \t\r\n' or c0 in _BAD_FIRST:
        return False
    if c0 in '-?:' and (len(s) == 1 or s[1] in ' \t\r\n'):
        return False
    if s[-1] == ' ' or s[-1] == ':':
        return False
    if ': ' in s or ' #' in s or '\t' in s or '\n' in s or '\r' in s:
        return False
    if any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in s) or '\ufeff' in s:
        return False
    return True


def _quote(s: str) -> str:
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == '\\':
            out.append('\\\\')
        elif ch == '\n':
            out.append('\\n')
        elif ch == '\t':
            out.append('\\t')
        elif ch == '\r':
            out.append('\\r')
        elif o < 0x20 or o == 0x7F:
            out.append(f'\\x{o:02x}')
        else:
            out.append(ch)
    out.append('"')
    return ''.join(out)


def _scalar(v: Any) -> str:
    if v is None:
        return '~'
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    s = str(v)
    return s if _plain_ok(s) else _quote(s)


def _is_block(v: Any) -> bool:
    return isinstance(v, (dict, list, tuple)) and len(v) > 0


def _emit(v: Any, indent: int) -> List[str]:
    """Lines (without newline) of a non-empty block collection at column ``indent``."""
    pad = ' ' * indent
    lines: List[str] = []
    if isinstance(v, dict):
        for k, val in v.items():
            key = _scalar(k)
            if _is_block(val):
                lines.append(f'{pad}{key}:')
                lines.extend(_emit(val, indent + 2))
            elif isinstance(val, (list, tuple)):
                lines.append(f'{pad}{key}:')
                lines.append(f'{pad}  []')
            elif isinstance(val, dict):
                lines.append(f'{pad}{key}:')
                lines.append(f'{pad}  {{}}')
            else:
                lines.append(f'{pad}{key}: {_scalar(val)}')
    else:
        for item in v:
            if _is_block(item):
                sub = _emit(item, indent + 2)
                lines.append(f'{pad}- {sub[0][indent + 2:]}')
                lines.extend(sub[1:])
            elif isinstance(item, (list, tuple)):
                lines.append(f'{pad}- []')
            elif isinstance(item, dict):
                lines.append(f'{pad}- {{}}')
            else:
                lines.append(f'{pad}- {_scalar(item)}')
    return lines


def dump_yaml(node: Any) -> str:
    """Emit ``node`` the way ``YAML::Dump`` / ``operator<<`` of yaml-cpp does (no final newline)."""
    if _is_block(node):
        return '\n'.join(_emit(node, 0))
    if isinstance(node, (list, tuple)):
        return '[]'
    if isinstance(node, dict):
        return '{}'
    return _scalar(node)

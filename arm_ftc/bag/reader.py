"""Read rosbag2 MCAP bags through mcap's reader, checking every CRC.

read_raw and read_bag give the messages in log-time order, bag_metadata the metadata records,
bag_topics the channels and counts of the summary, read_arrays JointState, Float64MultiArray and
Clock topics as numpy arrays (chunks read with mcap's record classes, the payloads that share a
layout decoded together). A path is a bag directory (the files its metadata.yaml lists, else its
*.mcap files) or one .mcap file.

A file that is not whole raises BagError: one line naming it, what is wrong, and that
`arm-ftc recover` rewrites what is intact as a new bag.
"""
from contextlib import contextmanager
from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import struct
from typing import Any, NamedTuple
import zlib

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Metadata
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
import numpy as np
import yaml

from .metadata import CRC_KEY, metadata_crc

MAGIC = b'\x89MCAP0\r\n'
JOINT_STATE = 'sensor_msgs/msg/JointState'
MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
CLOCK = 'rosgraph_msgs/msg/Clock'
_FOOTER = 29  # opcode, length, summary start, summary offset start, summary CRC
_RECORD = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQ')  # channel id, sequence, log time


class BagError(ValueError):
    """A bag that cannot be read as it is; str() is one line: what is wrong, what to do."""


def _damaged(path, what):
    return BagError(f'{path}: {what}; `arm-ftc recover {path} OUT_DIR` writes what is intact '
                    'as a new bag')


def error_text(error):
    """Return what went wrong in `error`, on one line."""
    if isinstance(error, CRCValidationError):
        return 'its CRC does not match'
    return ' '.join(str(error).split()) or type(error).__name__


class RawMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int


class BagMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    message: Any


def bag_files(path):
    """Return the MCAP files of a bag directory, or [path] for a file."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f'{path}: no such file or directory')
    listing = path / 'metadata.yaml'
    if listing.is_file():
        try:
            info = yaml.safe_load(listing.read_text(encoding='utf-8'))
            files = [path / name for name in info['rosbag2_bagfile_information']
                     ['relative_file_paths']]
        except (OSError, ValueError, yaml.YAMLError, LookupError, TypeError):
            raise BagError(f'{listing} is not rosbag2 metadata; move it away to read the .mcap '
                           f'files of {path}') from None
        if files:
            return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in {path}')
    return files


@contextmanager
def _opened(path):
    """Yield (file, mcap reader, summary) of a finished MCAP file whose summary CRC matches."""
    with open(path, 'rb') as file:
        size = os.fstat(file.fileno()).st_size
        if file.read(8) != MAGIC:
            raise BagError(f'{path}: not an MCAP file (it does not begin with the MCAP magic)')
        file.seek(max(size - 8 - _FOOTER, 0))
        footer = file.read(_FOOTER + 8)
        if size < 16 + _FOOTER or footer[-8:] != MAGIC or footer[0] != 0x02:
            raise _damaged(path, f'it ends at byte {size} without the summary that closes a bag '
                           '(the recording was killed, or the disk filled)')
        summary_start, _, crc = struct.unpack_from('<QQI', footer, 9)
        start = summary_start or size - 8 - _FOOTER
        file.seek(start)
        if crc and zlib.crc32(file.read(size - 12 - start)) != crc:
            raise _damaged(path, f'its summary (bytes {start}-{size}) is damaged: its CRC '
                           'does not match')
        try:
            file.seek(0)
            reader = make_reader(file, validate_crcs=True)
            summary = reader.get_summary()
        except Exception as error:  # a summary with a valid CRC that mcap cannot parse
            raise _damaged(path, f'its summary cannot be read ({error_text(error)})') from None
        if summary is None:
            raise _damaged(path, 'it has no summary')
        yield file, reader, summary


def _chunk_data(file, path, summary, number):
    """Return the records of chunk `number`, decompressed and CRC checked."""
    index = summary.chunk_indexes[number]
    start = index.chunk_start_offset
    try:
        file.seek(start + 9)
        chunk = Chunk.read(ReadDataStream(file))
        if chunk.uncompressed_size != index.uncompressed_size:
            raise ValueError('its size differs from the summary')
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        return stream.read(size)
    except Exception as error:
        raise _damaged(path, f'chunk {number + 1} of {len(summary.chunk_indexes)} (bytes '
                       f'{start}-{start + index.chunk_length}) is damaged '
                       f'({error_text(error)})') from None


def read_raw(path, topics=None):
    """Yield the RawMessages of `topics` (all when None) in log-time order."""
    topics = [topics] if isinstance(topics, str) else topics
    for name in bag_files(path):
        with _opened(name) as (file, reader, summary):
            try:
                for schema, channel, message in reader.iter_messages(topics=topics):
                    yield RawMessage(channel.topic, schema.name if schema else '',
                                     message.log_time, message.data, message.publish_time)
            except Exception as error:
                for number in range(len(summary.chunk_indexes)):
                    _chunk_data(file, name, summary, number)  # raises for the damaged chunk
                raise _damaged(name, f'it cannot be read ({error_text(error)})') from None


def read_bag(path, topics=None):
    """Yield BagMessages (deserialized by rclpy) of `topics` in log-time order."""
    import importlib

    from rclpy.serialization import deserialize_message
    classes = {}
    for raw in read_raw(path, topics):
        if raw.type_name not in classes:
            package, namespace, name = raw.type_name.split('/')
            classes[raw.type_name] = getattr(importlib.import_module(f'{package}.{namespace}'),
                                             name)
        yield BagMessage(raw.topic, raw.type_name, raw.log_time_ns,
                         deserialize_message(raw.data, classes[raw.type_name]))


def bag_metadata_records(path):
    """Return every metadata record as (name, {key: value}), in file order, CRCs checked."""
    records = []
    for name in bag_files(path):
        with _opened(name) as (file, _, summary):
            for index in summary.metadata_indexes:
                where = (f'its metadata record {index.name!r} (bytes {index.offset}-'
                         f'{index.offset + index.length})')
                file.seek(index.offset + 9)
                try:
                    record = Metadata.read(ReadDataStream(io.BytesIO(file.read(index.length))))
                except Exception as error:
                    raise _damaged(name, f'{where} cannot be read ({error_text(error)})') from None
                data = dict(record.metadata)
                crc = data.pop(CRC_KEY, None)
                if record.name != index.name or crc not in (None, metadata_crc(index.name, data)):
                    raise _damaged(name, f'{where} is damaged: its CRC does not match')
                records.append((record.name, data))
    return records


def bag_metadata(path):
    """Return the metadata records by name; of a repeated name, the last (as rosbag2 does)."""
    return dict(bag_metadata_records(path))


def bag_topics(path):
    """Map each topic to {type, message_encoding, metadata, message_count} of the summary."""
    topics = {}
    for name in bag_files(path):
        with _opened(name) as (_, _, summary):
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                entry = topics.setdefault(channel.topic, {
                    'type': schema.name if schema else '', 'message_encoding':
                    channel.message_encoding, 'metadata': dict(channel.metadata),
                    'message_count': 0})
                entry['message_count'] += counts.get(channel_id, 0)
    return topics


@dataclass
class TopicArrays:
    """A topic as arrays, one row per message in log-time order.

    `arrays`: position, velocity, effort (JointState), data (Float64MultiArray), none (Clock).
    `stamp_ns`: the header stamp or the clock; None for Float64MultiArray. `names`: the joint
    names or dimension labels; `info`: frame_id, or dims and data_offset.
    """

    topic: str
    type_name: str
    log_time_ns: np.ndarray
    stamp_ns: Any
    arrays: dict = field(default_factory=dict)
    names: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __getitem__(self, key):
        return self.arrays[key]

    def __len__(self):
        return len(self.log_time_ns)


def _layout(type_name, data):
    """Return (what must match across messages, info, [(field, offset of its doubles, count)])."""
    at, fields = 4, []

    def count():
        nonlocal at
        at += 4 + (-(at - 4) % 4)
        return struct.unpack_from('<I', data, at - 4)[0]

    def string():
        nonlocal at
        size = count()
        at += size
        return bytes(data[at - size:at - 1]).decode('utf-8')

    def doubles(name):
        nonlocal at
        size = count()
        at += -(at - 4) % 8 if size else 0
        fields.append((name, at, size))
        at += 8 * size

    if type_name == MULTI_ARRAY:
        dims = [(string(), count(), count()) for _ in range(count())]
        info = {'dims': dims, 'data_offset': count()}
        doubles('data')
        key = dims
    elif type_name in (JOINT_STATE, CLOCK):
        at = 12  # after the stamp
        info = {'frame_id': string()} if type_name == JOINT_STATE else {}
        key = [string() for _ in range(count())] if type_name == JOINT_STATE else []
        for name in ('position', 'velocity', 'effort') if type_name == JOINT_STATE else ():
            doubles(name)
    else:
        raise BagError(f'arrays of {type_name} are not supported, only of {JOINT_STATE}, '
                       f'{MULTI_ARRAY} and {CLOCK}')
    if at != len(data):
        raise ValueError(f'{len(data)} bytes for a layout of {at}')
    return (key, [size for *_, size in fields]), info, fields


def _arrays(topic, type_name, log_times, payloads):
    """Decode the payloads of one topic, which must share one layout, together."""
    if not payloads:
        return TopicArrays(topic, type_name, np.empty(0, np.int64),
                           None if type_name == MULTI_ARRAY else np.empty(0, np.int64))
    try:
        (match, _), info, fields = _layout(type_name, payloads[0])
        rows = np.frombuffer(b''.join(payloads), np.uint8).reshape(len(payloads), -1)
        fixed = np.ones(rows.shape[1], bool)
        fixed[4:12] = type_name == MULTI_ARRAY  # elsewhere the stamp
        for _, start, size in fields:
            fixed[start:start + 8 * size] = False
        if not (rows[:, fixed] == rows[:1, fixed]).all():
            raise ValueError('the bytes around the numbers differ')
    except (ValueError, struct.error, UnicodeDecodeError) as error:
        raise BagError(f'{topic}: its messages are not all of one layout, as the graph '
                       f'publishes them ({error_text(error)})') from None
    order = np.argsort(np.array(log_times, np.int64), kind='stable')
    stamp = None
    if type_name != MULTI_ARRAY:
        sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
        nanosec = np.ascontiguousarray(rows[:, 8:12]).view('<u4')[:, 0]
        stamp = (sec * 1_000_000_000 + nanosec)[order]
    arrays = {name: np.ascontiguousarray(rows[:, start:start + 8 * size]).view('<f8')[order]
              for name, start, size in fields}
    names = [dim[0] for dim in match] if type_name == MULTI_ARRAY else list(match)
    return TopicArrays(topic, type_name, np.array(log_times, np.int64)[order], stamp, arrays,
                       names, info)


def read_arrays(path, topics):
    """Return {topic: TopicArrays} of JointState, Float64MultiArray or Clock `topics`."""
    found = {}  # topic -> (type, log times, payloads)
    for name in bag_files(path):
        with _opened(name) as (file, _, summary):
            wanted = {channel_id: channel.topic for channel_id, channel in summary.channels.items()
                      if channel.topic in topics}
            for channel_id, topic in wanted.items():
                schema = summary.schemas.get(summary.channels[channel_id].schema_id)
                type_name = schema.name if schema else ''
                if found.setdefault(topic, (type_name, [], []))[0] != type_name:
                    raise BagError(f'{name}: topic {topic} has more than one type')
            for number, index in enumerate(summary.chunk_indexes):
                if not wanted.keys() & index.message_index_offsets.keys():
                    continue
                data, at = _chunk_data(file, name, summary, number), 0
                while at < len(data):
                    opcode, length = _RECORD.unpack_from(data, at)
                    if opcode == 0x05:
                        channel_id, _, log_time = _MESSAGE.unpack_from(data, at + 9)
                        if channel_id in wanted:
                            _, times, payloads = found[wanted[channel_id]]
                            times.append(log_time)
                            payloads.append(data[at + 31:at + 9 + length])
                    at += 9 + length
    missing = [topic for topic in topics if topic not in found]
    if missing:
        raise KeyError(f'{path} has no topic {missing[0]}')
    return {topic: _arrays(topic, *found[topic]) for topic in topics}


def read_topic_arrays(path, topic):
    """Return one topic as TopicArrays (see read_arrays)."""
    return read_arrays(path, [topic])[topic]

"""
Read rosbag2 MCAP bags through mcap's reader and record classes, checking every CRC.

A path is a bag directory (the files its metadata.yaml lists, else its *.mcap) or an .mcap file.
A file that is not whole raises BagError: one line that names it, says what is wrong and that
`arm-ftc recover` makes a new bag of what is intact.
"""
from collections import namedtuple
from contextlib import contextmanager
import importlib
import io
import os
from pathlib import Path
import struct
import zlib

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Metadata
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
import yaml

from .rosbag2 import CRC_KEY, metadata_crc

MAGIC = b'\x89MCAP0\r\n'
NOT_MCAP = 'not a readable MCAP file (it does not begin with the MCAP magic)'
_FOOTER = 29  # opcode, length, summary start, summary offset start, summary CRC
_INDEX = struct.Struct('<BQHI')  # a MessageIndex record: opcode, length, channel, entries' size
# libyaml's parser where PyYAML was built with it: every read of a bag parses metadata.yaml
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class BagError(ValueError):
    """A bag that cannot be read as it is; str() is one line: what is wrong, what to do."""


def damaged(path, what):
    """Return the BagError of a file `path` that is not whole because of `what`."""
    return BagError(f'{path}: {what}; `arm-ftc recover {path} OUT_DIR` writes what is intact '
                    'as a new bag')


def error_text(error):
    """Return what went wrong in `error`, on one line."""
    if isinstance(error, CRCValidationError):
        return 'its CRC does not match'
    return ' '.join(str(error).split()) or type(error).__name__


RawMessage = namedtuple('RawMessage', 'topic type_name log_time_ns data publish_time_ns')
BagMessage = namedtuple('BagMessage', 'topic type_name log_time_ns message')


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
            info = yaml.load(listing.read_text(encoding='utf-8'), Loader=_YAML_LOADER)
            names = info['rosbag2_bagfile_information']['relative_file_paths']
        except (OSError, ValueError, yaml.YAMLError, LookupError, TypeError):
            raise BagError(f'{listing} is not rosbag2 metadata; move it away to read the .mcap '
                           f'files of {path}') from None
        if names:
            files = [path / str(name) for name in names]
            lost = next((file for file in files if not file.is_file()), None)
            if lost is not None:
                others = sorted({p.name for p in path.glob('*.mcap')} - set(map(str, names)))
                holds = f'it holds {others[0]!r}' if others else 'it holds no other .mcap file'
                raise BagError(f'{listing} names {lost.name!r}, which is not in {path} ({holds}'
                               '): rename the file back, or move metadata.yaml away to read the '
                               '.mcap files there')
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
            raise BagError(f'{path}: {NOT_MCAP}')
        file.seek(max(size - 8 - _FOOTER, 0))
        footer = file.read(_FOOTER + 8)
        start, _, crc = struct.unpack_from('<QQI', footer.rjust(_FOOTER + 8), 9)
        if size < 16 + _FOOTER or footer[-8:] != MAGIC or footer[0] != 0x02 or not start:
            raise damaged(path, f'it ends at byte {size} without the summary that closes a bag '
                          '(the recording was killed, or the disk filled)')
        file.seek(start)
        if crc and zlib.crc32(file.read(size - 12 - start)) != crc:
            raise damaged(path, f'its summary (bytes {start}-{size}) is damaged: its CRC does '
                          'not match')
        try:
            file.seek(0)
            reader = make_reader(file, validate_crcs=True)
            summary = reader.get_summary()
        except Exception as error:  # a summary with a valid CRC that mcap cannot parse
            raise damaged(path, f'its summary cannot be read ({error_text(error)})') from None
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
        raise damaged(path, f'chunk {number + 1} of {len(summary.chunk_indexes)} (bytes '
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
                raise damaged(name, f'it cannot be read ({error_text(error)})') from None


def read_bag(path, topics=None):
    """Yield BagMessages (deserialized by rclpy) of `topics` in log-time order."""
    from rclpy.serialization import deserialize_message
    for raw in read_raw(path, topics):
        package, namespace, name = raw.type_name.split('/')
        kind = getattr(importlib.import_module(f'{package}.{namespace}'), name)
        yield BagMessage(raw.topic, raw.type_name, raw.log_time_ns,
                         deserialize_message(raw.data, kind))


def _indexed(file, data, index, key):
    """Return the log times, payload offsets and sizes of channel `key` in a chunk's `data`."""
    import numpy as np
    file.seek(index.message_index_offsets[key])
    opcode, _, channel, size = _INDEX.unpack(file.read(_INDEX.size))
    entries = np.frombuffer(file.read(size), '<u8').reshape(-1, 2)
    starts = entries[:, 1].astype(np.int64)
    if opcode != 0x07 or channel != key or (starts > len(data) - 31).any():
        raise ValueError('it is not a message index of this chunk')
    head = np.frombuffer(data, np.uint8)[starts[:, None] + np.arange(31)]  # up to the payload
    if not ((head[:, 0] == 0x05).all() and (head[:, 9:11].copy().view('<u2')[:, 0] == key).all()
            and (head[:, 15:23].copy().view('<u8')[:, 0] == entries[:, 0]).all()):
        raise ValueError('it points at other records')
    return entries[:, 0].tolist(), (starts + 31).tolist(), (
        head[:, 1:9].copy().view('<u8')[:, 0] - 22).tolist()


def read_payloads(path, topics):
    """Return {topic: (type name, log times, payloads in file order)} of `topics`."""
    found = {}
    for name in bag_files(path):
        with _opened(name) as (file, _, summary):
            wanted = {key: channel.topic for key, channel in summary.channels.items()
                      if channel.topic in topics}
            for key, topic in wanted.items():
                schema = summary.schemas.get(summary.channels[key].schema_id)
                found.setdefault(topic, (schema.name if schema else '', [], []))
            for number, index in enumerate(summary.chunk_indexes):
                keys = sorted(wanted.keys() & index.message_index_offsets.keys())
                data = _chunk_data(file, name, summary, number) if keys else b''
                for key in keys:
                    try:
                        times, starts, sizes = _indexed(file, data, index, key)
                    except (ValueError, struct.error) as error:
                        raise damaged(name, f'the message index of chunk {number + 1} does not '
                                      f'match the chunk ({error_text(error)})') from None
                    found[wanted[key]][1].extend(times)
                    found[wanted[key]][2].extend(data[s:s + n] for s, n in zip(starts, sizes))
    missing = [topic for topic in topics if topic not in found]
    if missing:
        raise KeyError(f'{path} has no topic {missing[0]}')
    return {topic: found[topic] for topic in topics}


def bag_metadata(path):
    """Return the metadata records by name, CRCs checked; of a repeated name, the last."""
    records = {}
    for name in bag_files(path):
        with _opened(name) as (file, _, summary):
            for index in summary.metadata_indexes:
                where = (f'its metadata record {index.name!r} (bytes {index.offset}-'
                         f'{index.offset + index.length})')
                file.seek(index.offset + 9)
                try:
                    record = Metadata.read(ReadDataStream(io.BytesIO(file.read(index.length - 9))))
                except Exception as error:
                    raise damaged(name, f'{where} cannot be read ({error_text(error)})') from None
                data = dict(record.metadata)
                if record.name != index.name or data.pop(CRC_KEY, None) not in (
                        None, metadata_crc(index.name, data)):
                    raise damaged(name, f'{where} is damaged: its CRC does not match')
                records[record.name] = data
    return records


def bag_topics(path):
    """Map each topic to {type, message_encoding, metadata, message_count} of the summary."""
    topics = {}
    for name in bag_files(path):
        with _opened(name) as (_, _, summary):
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for key, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                topics.setdefault(channel.topic, {
                    'type': schema.name if schema else '', 'message_count': 0, 'metadata': dict(
                        channel.metadata), 'message_encoding': channel.message_encoding})
                topics[channel.topic]['message_count'] += counts.get(key, 0)
    return topics

"""
`arm-ftc recover BROKEN.mcap OUT_DIR`: a new bag of what is intact in a damaged or cut one.

The file is walked record by record. A chunk is kept if its CRC matches, a metadata record if
its CRC_KEY does, the writer's catalog of schemas and channels if its CRC does. Where a record
cannot be parsed or runs past the end, the walk resumes at the next chunk whose CRC matches:
only a chunk proves where it starts; so a file whose magic is damaged is walked all the same,
and refused only when no record of it is intact. The new bag of a lockstep run ends at its last
complete step: the last step that every per-step topic reached (topics.TOPICS under the names
the bag records them with), so neither a topic published once (robot_description) nor the
messages the recorder kept apart (`<topic>/rejected`) cut it short. Each loss is listed: its
bytes and why.
"""
from dataclasses import dataclass, field
import io
import mmap
import os
from pathlib import Path
import struct
import zlib

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
import yaml

from .reader import BagError, error_text, MAGIC, NOT_MCAP
from .rosbag2 import CRC_KEY, metadata_crc, parse_qos_profiles
from .writer import BagWriter, CATALOG, CONFIG_RECORD, REJECTED, ROSBAG2_RECORD, TOPICS_RECORD

_RECORD = struct.Struct('<BQ')
_CHUNK_HEAD = 8 + 8 + 8 + 4 + 4  # times, size, CRC, length of the compression name
_MAX_CHUNK = 1 << 31  # larger than any chunk a writer makes: a damaged size


@dataclass
class RecoveryResult:
    """What recover() kept, and what it lost (one line each)."""

    output_directory: Path
    messages: int = 0
    chunks: int = 0
    topics: dict = field(default_factory=dict)
    losses: list = field(default_factory=list)


class _Walk:
    """What the records of one file hold, and the byte ranges that hold nothing usable."""

    def __init__(self, data):
        self.data, self.starts, self.metadata, self.losses = data, [], [], []
        self.schemas, self.channels = ({}, {}), ({}, {})  # (CRC checked, bare) records by id
        self.ends = {}  # channel id -> its last log time

    def lose(self, start, end, why):
        self.losses.append([f'bytes {start}-{end} ({end - start} bytes): {why}', 0])

    def chunk(self, at):
        """Return the records of the intact chunk at `at`, and its end."""
        length = _RECORD.unpack_from(self.data, at)[1]
        chunk = Chunk.read(ReadDataStream(io.BytesIO(self.data[at + 9:at + 9 + length])))
        if self.data[at] != 0x06 or not chunk.uncompressed_crc or (
                chunk.uncompressed_size > _MAX_CHUNK):
            raise ValueError('not a chunk with a CRC')
        return breakup_chunk(chunk, validate_crc=True), at + 9 + _CHUNK_HEAD + len(
            chunk.compression.encode()) + 8 + len(chunk.data)

    def next_chunk(self, at):
        while (at := self.data.find(b'\x06', at)) >= 0:
            try:
                self.chunk(at)
                return at
            except Exception:
                at += 1
        return len(self.data)

    def take(self, records, bare):
        for record in records:
            if isinstance(record, Message):
                self.ends[record.channel_id] = max(record.log_time,
                                                   self.ends.get(record.channel_id, 0))
            elif isinstance(record, (Schema, Channel)):
                kind = self.schemas if isinstance(record, Schema) else self.channels
                kind[bare].setdefault(record.id, record)

    def run(self):
        data, at, lost_chunk = self.data, 8, None
        while at < len(data):
            opcode, length = _RECORD.unpack_from(data, at) if at + 9 <= len(data) else (0, 0)
            end = at + 9 + length
            try:
                if not 0 < opcode < 0x10 or end > len(data):
                    raise ValueError('no record')
                body = ReadDataStream(io.BytesIO(data[at + 9:end]))
                if opcode == 0x06:
                    end, lost_chunk = self.take_chunk(at, end)
                elif opcode == 0x07 and lost_chunk:  # the message index of a lost chunk
                    lost_chunk[1] += (length - 6) // 16
                elif opcode == 0x0C:
                    self.take_metadata(Metadata.read(body), at, end)
                elif opcode == 0x09:
                    self.take_catalog(Attachment.read(body), at, end)
                elif opcode in (0x03, 0x04):  # bare: from a summary, say
                    self.take([(Schema if opcode == 0x03 else Channel).read(body)], True)
                elif opcode == 0x02:  # the footer: only the closing magic follows
                    return
            except Exception:
                resume = self.next_chunk(at + 1)
                self.lose(at, resume, 'a record cut off by the end of the file (the writer '
                          'stopped mid-write)' if resume == len(data) and end > len(data)
                          else 'unreadable records')
                at, lost_chunk = resume, None
                continue
            at = end

    def take_chunk(self, at, end):
        """Keep the chunk at `at` or count it lost; return its end, and its loss if lost."""
        try:
            records, chunk_end = self.chunk(at)
        except Exception as error:
            self.lose(at, end, f'a damaged chunk ({error_text(error)})')
            return end, self.losses[-1]
        self.take(records, False)
        self.starts.append(at)
        return chunk_end, None

    def take_metadata(self, record, start, end):
        data = dict(record.metadata)
        if data.pop(CRC_KEY, None) not in (None, metadata_crc(record.name, data)):
            self.lose(start, end, f'the metadata record {record.name!r} is damaged (its CRC '
                      'does not match)')
        elif record.name != ROSBAG2_RECORD:  # the new bag gets its own
            self.metadata.append((record.name, data))

    def take_catalog(self, record, start, end):
        if record.name != CATALOG:
            return
        if struct.unpack_from('<I', self.data, end - 4)[0] != zlib.crc32(
                self.data[start + 9:end - 4]):
            return self.lose(start, end, 'the catalog of schemas and channels is damaged (its '
                             'CRC does not match)')
        summary = make_reader(io.BytesIO(record.data)).get_summary()
        self.take([*summary.schemas.values(), *summary.channels.values()], False)


def _lockstep(metadata):
    try:
        document = yaml.safe_load(dict(metadata)[CONFIG_RECORD]['parameters_yaml'])
        return document['/**']['ros__parameters']['lockstep'] is True
    except Exception:  # not an arm_ftc run, or its parameters were lost
        return False


def _per_step(metadata, channels):
    """Return the ids of the channels of per-step topics: every step has one message on each."""
    # here, not at the top: the bag writer's process imports this package, and topics imports
    # rclpy, which that process does not need
    from .. import topics as graph_topics
    recorded = dict(metadata).get(TOPICS_RECORD)
    if recorded:
        names = {recorded.get(topic.name) for topic in graph_topics.TOPICS}
        return [key for key, channel in channels.items() if channel.topic in names]
    once = tuple('/' + topic.name for topic in graph_topics.LATCHED_TOPICS)
    return [key for key, channel in channels.items()  # its names were lost: by their ends
            if not channel.topic.endswith(REJECTED) and not channel.topic.endswith(once)]


def recover(source, out_directory, *, compression='zstd', overwrite=False):
    """Write every intact message of `source` (an .mcap file or its bag) as a new bag."""
    files = sorted(Path(source).glob('*.mcap')) if Path(source).is_dir() else [Path(source)]
    if len(files) != 1:
        raise BagError(f'{source}: a bag directory with one .mcap file, not {len(files)}')
    if Path(out_directory).resolve() == files[0].parent.resolve():
        raise BagError(f'{out_directory}: the new bag needs a directory of its own')
    with open(files[0], 'rb') as file:
        if os.fstat(file.fileno()).st_size <= len(MAGIC):
            raise BagError(f'{files[0]}: {NOT_MCAP}')
        with mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data:
            walk = _Walk(data)
            walk.run()
            if data[:len(MAGIC)] != MAGIC:
                if not (walk.starts or walk.metadata):
                    raise BagError(f'{files[0]}: {NOT_MCAP}, and no record of it is intact')
                walk.losses.insert(0, [f'bytes 0-{len(MAGIC)}: the MCAP magic is damaged (the '
                                       'new bag has its own)', 0])
            return _write_whole(walk, Path(out_directory), compression, overwrite)


def _write_whole(walk, out, compression, overwrite):
    """Write the new bag, or nothing: a bag that cannot be written whole (a full disk) goes."""
    made = []
    try:
        return _write(walk, out, compression, overwrite, made)
    except OSError as error:
        if not made:  # the directory was not ours to write in (taken, not writable)
            raise
        for path in (*made, made[0].with_name('metadata.yaml.partial')):
            path.unlink(missing_ok=True)
        raise BagError(f'cannot write {made[0]}: {error.strerror or error}; the part written is '
                       'removed: free some space, or recover into another directory') from None


def _write(walk, out, compression, overwrite, made):
    schemas = {**walk.schemas[True], **walk.schemas[False]}
    channels = {key: channel for key, channel in {**walk.channels[True], **walk.channels[False]}
                .items() if channel.schema_id in schemas}
    ends = [walk.ends[key] for key in _per_step(walk.metadata, channels) if key in walk.ends]
    last = min(ends, default=None) if _lockstep(walk.metadata) else None
    result, orphans, after = RecoveryResult(out, chunks=len(walk.starts)), 0, 0
    with BagWriter(out, compression=compression, overwrite=overwrite) as bag:
        made += [bag.mcap_path, bag.metadata_path]
        for name, data in walk.metadata:
            bag.add_metadata(name, data)
        for key, channel in sorted(channels.items()):
            schema = schemas[channel.schema_id]
            bag.add_topic(channel.topic, schema.name,
                          parse_qos_profiles(channel.metadata.get('offered_qos_profiles', '')),
                          serialization_format=channel.message_encoding,
                          type_description_hash=channel.metadata.get('topic_type_hash', ''),
                          definition=schema.data.decode('utf-8'),
                          definition_encoding=schema.encoding)
            result.topics.setdefault(channel.topic, 0)
        for start in walk.starts:
            for message in filter(lambda record: isinstance(record, Message),
                                  walk.chunk(start)[0]):
                channel = channels.get(message.channel_id)
                if channel is None:
                    orphans += 1
                elif last is not None and message.log_time > last:
                    after += 1
                else:
                    bag.write(channel.topic, message.data, message.log_time,
                              message.publish_time, sequence=message.sequence)
                    result.topics[channel.topic] += 1
    result.messages = sum(result.topics.values())
    result.losses = [f'{why}: {count} messages' if count else why for why, count in walk.losses]
    if orphans:
        result.losses.append(f'{orphans} messages whose channel or schema record is lost')
    if after:
        result.losses.append(f'{after} messages after the last complete step (log time '
                             f'{last / 1e9:.9g} s): their step is incomplete')
    return result

"""`arm-ftc recover BROKEN.mcap OUT_DIR`: a new bag of what is intact in a damaged or cut one.

The file is walked record by record from its magic. A chunk is kept when it decompresses and its
CRC matches; a metadata record when its CRC (metadata.CRC_KEY) matches; the writer's catalog
attachment when its CRC matches. A record that cannot be parsed, or whose length runs past the
end of the file, ends the walk there, and it resumes at the next chunk that parses with a
matching CRC: only a chunk can prove that it starts where it seems to. Schemas and channels come
from intact chunks or catalogs, else from bare records (the summary of a finished file).

The new bag ends at the last complete step, in a lockstep run the last log time at which every
topic has a message. Every loss is listed, with its bytes and why, and makes the exit status 1;
an input that cannot be recovered at all is an error, exit status 2.
"""
from dataclasses import dataclass, field
import io
import mmap
from pathlib import Path
import struct
import sys
import zlib

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
import yaml

from .metadata import CRC_KEY, metadata_crc, parse_qos_profiles
from .reader import BagError, error_text, MAGIC
from .writer import BagWriter, CATALOG, CONFIG_RECORD, ROSBAG2_RECORD

DESCRIPTION = 'Write every intact chunk of a damaged or unfinished MCAP bag as a new bag.'
_RECORD = struct.Struct('<BQ')
_CHUNK_HEAD = 8 + 8 + 8 + 4 + 4  # start and end time, size, CRC, compression string length
_MAX_CHUNK = 1 << 31  # bigger than any chunk a writer makes: a damaged size field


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
        self.data = data
        self.schemas, self.channels = ({}, {}), ({}, {})  # (CRC checked, bare records)
        self.metadata, self.spans, self.losses, self.chunks = [], [], [], 0
        self.end_times = {}  # channel id -> its last log time

    def lose(self, start, end, why):
        self.losses.append([f'bytes {start}-{end} ({end - start} bytes): {why}', 0])

    def chunk_records(self, at):
        """Return the records of the chunk at `at` and its end; raise if it is not intact."""
        opcode, length = _RECORD.unpack_from(self.data, at)
        chunk = Chunk.read(ReadDataStream(io.BytesIO(self.data[at + 9:at + 9 + length])))
        if opcode != 0x06 or chunk.uncompressed_crc == 0 or chunk.uncompressed_size > _MAX_CHUNK:
            raise ValueError('not a chunk with a CRC')
        return breakup_chunk(chunk, validate_crc=True), at + 9 + _CHUNK_HEAD + len(
            chunk.compression.encode()) + 8 + len(chunk.data)

    def next_chunk(self, at):
        while (at := self.data.find(b'\x06', at)) >= 0:
            try:
                self.chunk_records(at)
                return at
            except Exception:
                at += 1
        return len(self.data)

    def take(self, records, checked):
        for record in records:
            if isinstance(record, Schema):
                self.schemas[not checked].setdefault(record.id, record)
            elif isinstance(record, Channel):
                self.channels[not checked].setdefault(record.id, record)
            elif isinstance(record, Message):
                self.end_times[record.channel_id] = max(
                    record.log_time, self.end_times.get(record.channel_id, 0))

    def run(self):
        data, at, lost_chunk = self.data, 8, None
        while at < len(data):
            opcode, length = _RECORD.unpack_from(data, at) if at + 9 <= len(data) else (0, 0)
            end = at + 9 + length
            try:
                if not 0 < opcode < 0x10 or end > len(data):
                    raise ValueError('no record')
                body = io.BytesIO(data[at + 9:end])
                if opcode == 0x06:
                    end, lost_chunk = self.take_chunk(at, end)
                elif opcode == 0x07 and lost_chunk is not None:  # a lost chunk's message index
                    lost_chunk[1] += (length - 6) // 16
                elif opcode == 0x0C:
                    self.take_metadata(Metadata.read(ReadDataStream(body)), at, end)
                elif opcode == 0x09:
                    self.take_attachment(Attachment.read(ReadDataStream(body)), at, end)
                elif opcode in (0x03, 0x04):
                    kind = Schema if opcode == 0x03 else Channel
                    self.take([kind.read(ReadDataStream(body))], False)
                elif opcode == 0x05:
                    self.take([Message.read(ReadDataStream(body), length)], False)
                    self.spans.append((at, end))
                elif opcode == 0x02:  # the footer: only the closing magic follows
                    return
            except Exception:
                resume = self.next_chunk(at + 1)
                cut = resume == len(data) and end > len(data)
                self.lose(at, resume, 'a record cut off by the end of the file (the writer '
                          'stopped mid-write)' if cut else 'unreadable records')
                at = resume
                continue
            at = end

    def take_chunk(self, at, end):
        """Keep the chunk at `at`, or count it lost; return its end and its loss, if lost."""
        try:
            records, chunk_end = self.chunk_records(at)
        except Exception as error:
            self.lose(at, end, f'a damaged chunk ({error_text(error)})')
            return end, self.losses[-1]
        self.take(records, True)
        self.spans.append((at, chunk_end))
        self.chunks += 1
        return chunk_end, None

    def take_metadata(self, record, start, end):
        data = dict(record.metadata)
        if data.pop(CRC_KEY, None) not in (None, metadata_crc(record.name, data)):
            self.lose(start, end, f'the metadata record {record.name!r} is damaged (its CRC '
                      'does not match)')
        elif record.name != ROSBAG2_RECORD:  # the new bag gets its own
            self.metadata.append((record.name, data))

    def take_attachment(self, record, start, end):
        if record.name == CATALOG:
            crc, = struct.unpack_from('<I', self.data, end - 4)
            if crc != zlib.crc32(self.data[start + 9:end - 4]):
                self.lose(start, end, 'the channel catalog is damaged (its CRC does not match)')
            else:
                summary = make_reader(io.BytesIO(record.data)).get_summary()
                self.take([*summary.schemas.values(), *summary.channels.values()], True)


def _input_file(source):
    source = Path(source)
    files = sorted(source.glob('*.mcap')) if source.is_dir() else [source]
    if len(files) != 1:
        raise BagError(f'{source}: a bag directory with one .mcap file, not {len(files)}')
    return files[0]


def _lockstep(metadata):
    try:
        document = yaml.safe_load(dict(metadata)[CONFIG_RECORD]['parameters_yaml'])
        return document['/**']['ros__parameters']['lockstep'] is True
    except Exception:  # not an arm_ftc run, or its parameters were lost
        return False


def recover(source, out_directory, *, compression='zstd', overwrite=False):
    """Write every intact message of `source` (an .mcap file or its bag) as a new bag."""
    source = _input_file(source)
    with open(source, 'rb') as file:
        if file.read(8) != MAGIC:
            raise BagError(f'{source}: not an MCAP file (it does not begin with the MCAP magic)')
        if Path(out_directory).resolve() == source.parent.resolve():
            raise BagError(f'{out_directory}: the new bag needs a directory of its own')
        with mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data:
            walk = _Walk(data)
            walk.run()
            return _write(walk, Path(out_directory), compression, overwrite)


def _write(walk, out, compression, overwrite):
    schemas = {**walk.schemas[1], **walk.schemas[0]}
    channels = {key: channel for key, channel in {**walk.channels[1], **walk.channels[0]}.items()
                if channel.schema_id in schemas}
    last = min((walk.end_times[key] for key in channels if key in walk.end_times),
               default=None) if _lockstep(walk.metadata) else None
    result, orphans, after = RecoveryResult(out, chunks=walk.chunks), 0, 0
    with BagWriter(out, compression=compression, overwrite=overwrite) as bag:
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
        for start, end in walk.spans:
            records = walk.chunk_records(start)[0] if walk.data[start] == 0x06 else [
                Message.read(ReadDataStream(io.BytesIO(walk.data[start + 9:end])), end - start - 9)]
            for message in records:
                if not isinstance(message, Message):
                    continue
                channel = channels.get(message.channel_id)
                if channel is None:
                    orphans += 1
                elif last is not None and message.log_time > last:
                    after += 1
                else:
                    bag.write(channel.topic, message.data, message.log_time,
                              message.publish_time, sequence=message.sequence)
                    result.topics[channel.topic] += 1
                    result.messages += 1
    result.losses = [f'{why}: {count} messages' if count else why for why, count in walk.losses]
    if orphans:
        result.losses.append(f'{orphans} messages whose channel or schema record is lost')
    if after:
        result.losses.append(f'{after} messages after the last complete step (log time '
                             f'{last / 1e9:.9g} s): their step is incomplete')
    return result


def add_arguments(parser):
    """Add the arguments of `arm-ftc recover` to `parser`."""
    parser.add_argument('broken', help='the .mcap file (or its bag directory) to recover')
    parser.add_argument('out', help='the directory of the new bag')
    parser.add_argument('--compression', default='zstd', choices=['zstd', 'lz4', 'none'])
    parser.add_argument('--overwrite', action='store_true', help='replace a bag already in OUT')


def run(args):
    """Recover, print what was kept and lost; exit 1 if anything was lost, 2 on an error."""
    try:
        result = recover(args.broken, args.out, compression=args.compression,
                         overwrite=args.overwrite)
    except (OSError, ValueError) as error:
        hint = '; --overwrite replaces it' if isinstance(error, FileExistsError) else ''
        print(f'arm-ftc recover: {error_text(error)}{hint}', file=sys.stderr)
        return 2
    print(f'recovered {result.messages} messages from {result.chunks} intact chunks of '
          f'{args.broken} into {args.out}')
    for topic, count in result.topics.items():
        print(f'  {topic}: {count}')
    for loss in result.losses:
        print(f'lost {loss}')
    print('lost nothing' if not result.losses else
          f'{len(result.losses)} losses: the new bag holds everything else')
    return 1 if result.losses else 0


def main(argv=None):
    """Run `arm-ftc recover BROKEN OUT_DIR`."""
    import argparse
    parser = argparse.ArgumentParser(prog='arm-ftc recover', description=DESCRIPTION)
    add_arguments(parser)
    return run(parser.parse_args(argv))

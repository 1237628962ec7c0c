"""Recover a bag whose writer died (SIGKILL, power loss) into a valid, indexed rosbag2 bag.

A writer killed mid-run leaves an MCAP file with a header and some complete records, no
summary/footer, and possibly a torn last record (usually the chunk being written).  Recovery:

1. find the end of the last *complete* top-level record by walking the 9-byte record headers
   (``opcode``, ``length``) from the magic on -- a torn tail, an invalid opcode or the summary
   section ends the walk;
2. read that prefix with the mcap library's non-seeking :class:`mcap.stream_reader.StreamReader`
   (chunks emitted whole, ``EndOfFile`` at the end of the prefix is the normal end), decoding
   every chunk with CRC validation (a chunk that fails to decompress or validate is dropped and
   counted);
3. rewrite everything with :class:`arm_ftc.bag.writer.BagWriter`: the original schemas
   (definition text kept verbatim), channels (QoS and type hash from the channel metadata),
   messages with their log/publish times and sequence numbers, and the non-``rosbag2``
   Metadata records (e.g. the run configuration); ``metadata.yaml`` and the ``rosbag2``
   record are regenerated from what was recovered.

CLI: ``arm-ftc recover BROKEN OUT`` -> :func:`main`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import struct
import sys
from typing import Dict, Optional, Sequence, Tuple, Union

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader

from .metadata import parse_qos_profiles
from .writer import BagWriter, DEFAULT_CHUNK_SIZE, ROSBAG2_METADATA_NAME

__all__ = ['RecoveryResult', 'recover', 'complete_prefix_length', 'main']

MAGIC = b'\x89MCAP0\r\n'
_VALID_OPCODES = set(range(0x01, 0x10))
_SUMMARY_OPCODES = {0x02, 0x0F}  # Footer, DataEnd: the data section ends here


@dataclass
class RecoveryResult:
    """What :func:`recover` found and wrote."""

    output_directory: Path
    messages: int = 0                 # messages written to the recovered bag
    chunks: int = 0                   # complete chunks read
    bad_chunks: int = 0               # complete chunks that failed to decompress / CRC check
    topics: Dict[str, int] = field(default_factory=dict)  # topic -> recovered messages
    metadata_records: int = 0         # metadata records copied (rosbag2's own not counted)
    bytes_used: int = 0               # length of the readable prefix of the input
    bytes_dropped: int = 0            # bytes not read: torn tail, or a finished file's summary
    data_end_seen: bool = False       # the data section was complete (DataEnd read)
    orphan_messages: int = 0          # messages whose channel record was lost (dropped)
    stop_reason: str = ''             # set if reading stopped at an unparsable record

    def as_dict(self) -> Dict[str, object]:
        d = dict(self.__dict__)
        d['output_directory'] = str(self.output_directory)
        return d


class _Limited(io.RawIOBase):
    """Read-only view of the first ``limit`` bytes of a file."""

    def __init__(self, f, limit: int) -> None:
        self._f = f
        self._left = limit

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        n = min(len(b), self._left)
        if n <= 0:
            return 0
        got = self._f.readinto(memoryview(b)[:n])
        self._left -= got
        return got


def complete_prefix_length(path: Union[str, os.PathLike]) -> Tuple[int, bool]:
    """Bytes up to the end of the last complete data-section record, and whether the file
    reached its DataEnd/Footer (i.e. was finished)."""
    size = os.path.getsize(path)
    with open(path, 'rb') as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise McapError(f'{path}: not an MCAP file (bad magic)')
        pos = len(MAGIC)
        while pos + 9 <= size:
            f.seek(pos)
            op, length = struct.unpack('<BQ', f.read(9))
            if op not in _VALID_OPCODES:
                break
            end = pos + 9 + length
            if end > size:
                break  # torn record
            pos = end
            if op in _SUMMARY_OPCODES:
                return pos, True
        return pos, False


def recover(broken_mcap_path: Union[str, os.PathLike], out_directory: Union[str, os.PathLike],
            *, compression: Optional[str] = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
            overwrite: bool = False) -> RecoveryResult:
    """Rewrite every message of complete chunks of ``broken_mcap_path`` as a bag directory.

    ``broken_mcap_path`` may also be a bag directory holding a single ``.mcap`` file.
    """
    src = Path(broken_mcap_path)
    if src.is_dir():
        files = sorted(src.glob('*.mcap'))
        if len(files) != 1:
            raise ValueError(f'{src}: expected exactly one .mcap file, found {len(files)}')
        src = files[0]
    out = Path(out_directory)
    if out.resolve() == src.parent.resolve():
        raise ValueError("the output directory must differ from the input's directory")

    prefix, finished = complete_prefix_length(src)
    result = RecoveryResult(output_directory=out, bytes_used=prefix,
                            bytes_dropped=os.path.getsize(src) - prefix, data_end_seen=finished)

    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    channel_topic: Dict[int, str] = {}
    writer = BagWriter(out, compression=compression, chunk_size=chunk_size, overwrite=overwrite)
    f = open(src, 'rb')
    try:
        def on_record(rec) -> None:
            if isinstance(rec, Schema):
                schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                if rec.id in channels:
                    return
                channels[rec.id] = rec
                schema = schemas.get(rec.schema_id)
                type_name = schema.name if schema else ''
                if not type_name:
                    return  # schemaless channel: cannot be a rosbag2 topic
                writer.add_topic(
                    rec.topic, type_name,
                    parse_qos_profiles(rec.metadata.get('offered_qos_profiles', '')),
                    serialization_format=rec.message_encoding,
                    type_description_hash=rec.metadata.get('topic_type_hash', ''),
                    definition=schema.data.decode('utf-8'),
                    definition_encoding=schema.encoding,
                )
                channel_topic[rec.id] = rec.topic
            elif isinstance(rec, Message):
                topic = channel_topic.get(rec.channel_id)
                if topic is None:
                    result.orphan_messages += 1
                    return
                writer.write(topic, rec.data, rec.log_time, rec.publish_time,
                             sequence=rec.sequence)
                result.messages += 1
                result.topics[topic] = result.topics.get(topic, 0) + 1
            elif isinstance(rec, Metadata):
                if rec.name != ROSBAG2_METADATA_NAME:
                    writer.add_metadata(rec.name, dict(rec.metadata))
                    result.metadata_records += 1

        reader = StreamReader(io.BufferedReader(_Limited(f, prefix), 1 << 20),
                              emit_chunks=True, validate_crcs=False)
        records = reader.records
        while True:
            try:
                rec = next(records)
            except (StopIteration, EndOfFile):
                break  # end of the complete prefix: the normal end of an unfinished file
            except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                result.stop_reason = f'unreadable record: {exc}'
                break
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:  # damaged chunk: decompression or CRC failure
                    result.bad_chunks += 1
                    continue
                result.chunks += 1
                for r in inner:
                    on_record(r)
            elif isinstance(rec, (DataEnd, Footer)):
                break
            else:
                on_record(rec)
        for topic in writer.topics:
            result.topics.setdefault(topic, 0)
    finally:
        f.close()
        writer.close()
    return result


DESCRIPTION = 'Rewrite the complete chunks of an unfinished MCAP bag as a valid bag.'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('broken', help='the .mcap file (or its bag directory) to recover')
    parser.add_argument('out', help='new bag directory to write')
    parser.add_argument('--compression', default='zstd', choices=['lz4', 'zstd', 'none'])
    parser.add_argument('--overwrite', action='store_true',
                        help='replace a bag already in OUT')


def run(args: argparse.Namespace) -> int:
    try:
        res = recover(args.broken, args.out, compression=args.compression,
                      overwrite=args.overwrite)
    except (OSError, ValueError, McapError) as exc:
        print(f'arm-ftc recover: error: {exc}', file=sys.stderr)
        return 2
    state = 'complete data section' if res.data_end_seen else 'unfinished file'
    print(f"recovered {res.messages} messages in {res.chunks} chunks from {args.broken} "
          f"({state}; {res.bytes_dropped} trailing bytes dropped"
          f"{'; %d damaged chunks' % res.bad_chunks if res.bad_chunks else ''}) -> {args.out}")
    for topic, n in res.topics.items():
        print(f'  {topic}: {n}')
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``arm-ftc recover BROKEN OUT``: recover a killed recording into a new bag directory."""
    parser = argparse.ArgumentParser(prog='arm-ftc recover', description=DESCRIPTION)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())

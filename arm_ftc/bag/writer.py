"""Write rosbag2 bags (MCAP storage) the way ROS 2 Jazzy's ``ros2 bag record -s mcap`` does.

Layout of a bag directory ``<dir>`` (``rosbag2_cpp::writers::SequentialWriter``)::

    <dir>/<basename(dir)>_0.mcap
    <dir>/metadata.yaml

The MCAP file follows ``rosbag2_storage_mcap/src/mcap_storage.cpp`` (ros2/rosbag2, metadata
version 9 as in Jazzy 0.26.x):

* Header profile ``"ros2"``;
* one Schema per message type: name ``pkg/msg/Type``, encoding ``"ros2msg"``, data = the
  concatenated definition text (:mod:`arm_ftc.bag.definitions`);
* one Channel per topic: message encoding = serialization format (``"cdr"``), channel metadata
  ``offered_qos_profiles`` (the YAML dump of the QoS sequence, see
  :func:`arm_ftc.bag.metadata.serialize_qos_profiles`) and ``topic_type_hash``
  (``RIHS01_...``);
* Messages: log time = receive time, publish time = send time (both ns);
* a Metadata record named ``"rosbag2"`` whose key ``serialized_metadata`` holds
  ``YAML::Dump(BagMetadata)`` -- written once when the bag is opened and again on close
  (``SequentialWriter::open`` / ``close`` call ``storage_->update_metadata``);
* chunked, indexed (message indexes, chunk indexes, statistics, summary offsets, repeated
  schemas and channels in the summary).

Deliberate differences from the C++ plugin (all still valid MCAP / rosbag2):

* chunks are compressed: ``zstd`` by default (as rosbag2's ``zstd_fast``/``zstd_small``
  storage presets do; needs the ``zstandard`` module, pinned in requirements.txt), ``lz4``
  (the ``lz4`` module) or ``"none"`` (rosbag2's plain default).  As in rosbag2, this chunk
  compression is internal to the storage plugin, so ``compression_format`` /
  ``compression_mode`` in ``metadata.yaml`` stay ``""``;
* chunk CRCs are written (rosbag2 sets ``noChunkCRC``) -- they let :mod:`.recover` reject a
  damaged chunk;
* the file is fully deterministic: no wall-clock time is stored anywhere (the library string
  is fixed and ``ros_distro`` defaults to ``"jazzy"`` instead of reading ``$ROS_DISTRO``).

The MCAP layout is written by this module itself (:class:`_McapFile`), record for record
what ``mcap.writer.Writer`` (chunked, ``IndexType.ALL``, repeated schemas/channels,
statistics, summary offsets, chunk CRCs, no data-section CRC) writes for the same calls --
the records are encoded with ``mcap.records``.  Only the per-message path is different: a
message is one precompiled ``struct`` pack appended to the open chunk's ``bytearray`` plus its
offset; chunk statistics, message indexes and the bag bookkeeping are computed with numpy when
the chunk is closed (or :attr:`BagWriter.info` is read), which makes writing about ten times
faster than going through ``Writer.add_message``.

Times passed to :meth:`BagWriter.write` are simulation times in integer nanoseconds.
"""

from __future__ import annotations

import os
from pathlib import Path
import struct
import threading
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple, Union
import warnings
import zlib

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import __version__ as _MCAP_VERSION
from mcap.writer import MCAP0_MAGIC
import numpy as np

from .. import __version__ as _ARM_FTC_VERSION
from . import definitions
from .metadata import (
    BagInfo,
    qos_profiles_to_list,
    QosLike,
    serialize_qos_profiles,
    TopicInfo,
)

__all__ = ['BagWriter', 'DEFAULT_CHUNK_SIZE', 'LIBRARY', 'PROFILE']

PROFILE = 'ros2'
LIBRARY = f'arm_ftc.bag/{_ARM_FTC_VERSION} mcap-python/{_MCAP_VERSION}'
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap::DefaultChunkSize, used by rosbag2_storage_mcap
ROSBAG2_METADATA_NAME = 'rosbag2'
ROSBAG2_METADATA_KEY = 'serialized_metadata'

_COMPRESSION = {'lz4': 'lz4', 'zstd': 'zstd', 'none': '', '': ''}

# Message record: opcode, record length, channel id, sequence, log time, publish time (+ data)
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_MESSAGE_PACK = _MESSAGE_HEAD.pack
_MESSAGE_FIXED = _MESSAGE_HEAD.size - 9  # 22 bytes of fields before the data
# Chunk record up to the compression string: opcode, length, start, end, uncompressed size, CRC
_CHUNK_HEAD = struct.Struct('<BQQQQI')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
# MessageIndex record head: opcode, length, channel id, byte length of the (time, offset) pairs
_INDEX_HEAD = struct.Struct('<BQHI')
_ARANGE2 = np.arange(2)
_ARANGE8 = np.arange(8)


def _compressor(compression: str):
    """``bytes-like -> bytes`` for the chunk compression, as ``mcap.writer.Writer`` does it."""
    if compression == 'zstd':
        try:
            import zstandard
        except ImportError:
            return None
        # zstandard.compress(data) == ZstdCompressor(level=3).compress(data); cached here
        return zstandard.ZstdCompressor(level=3).compress
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError:
            return None
        return lz4.frame.compress
    return bytes


def _record(rec) -> bytes:
    rb = RecordBuilder()
    rec.write(rb)
    return rb.end()


def _as_bytes(data) -> bytes:
    """A message payload as bytes (memoryviews of any format by their raw bytes)."""
    return memoryview(data).tobytes()


class _McapFile:
    """The MCAP file of a bag: what ``mcap.writer.Writer(chunk_size, compression,
    IndexType.ALL, repeat_channels, repeat_schemas, use_chunking, use_statistics,
    use_summary_offsets, enable_crcs)`` writes, with a fast message path.

    The open chunk is ``buf`` (uncompressed records: schemas and channels registered since the
    last chunk, then messages) and ``offs`` (the chunk offset of every message record).  Not
    thread-safe by itself: :class:`BagWriter` holds its lock around every call.
    """

    def __init__(self, stream, chunk_size: int, compression: str) -> None:
        self.stream = stream
        self.chunk_size = chunk_size
        self.compression = compression
        self.compress = _compressor(compression)
        if self.compress is None:
            raise ImportError('zstandard' if compression == 'zstd' else compression)
        self.buf = bytearray()
        self.offs: List[int] = []
        self.accounted = 0           # messages of the open chunk already in the statistics
        self.chunk_lo = 0            # log time range of the open chunk's accounted messages
        self.chunk_hi = 0
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.chunk_indexes: List[ChunkIndex] = []
        self.metadata_indexes: List[MetadataIndex] = []
        self.metadata_count = 0
        self.message_count = 0
        self.channel_counts: Dict[int, int] = {}  # in order of each channel's first message
        self.start_time = 0          # statistics: min / max log time
        self.end_time = 0
        # rosbag2 SequentialWriter bookkeeping: running minimum and max(t - running minimum)
        self.starting_time: Optional[int] = None
        self.duration = 0

    # -------------------------------------------------------------------- records
    def start(self, profile: str, library: str) -> None:
        self.stream.write(MCAP0_MAGIC)
        self.stream.write(_record(Header(profile, library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self.schemas) + 1, data=data, encoding=encoding, name=name)
        self.schemas[schema.id] = schema
        self.buf += _record(schema)
        self.maybe_finalize()
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Dict[str, str]) -> int:
        channel = Channel(id=len(self.channels) + 1, topic=topic,
                          message_encoding=message_encoding, metadata=metadata,
                          schema_id=schema_id)
        self.channels[channel.id] = channel
        self.buf += _record(channel)
        self.maybe_finalize()
        return channel.id

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """A Metadata record in the data section (the open chunk stays open, as in mcap)."""
        rec = _record(Metadata(name=name, metadata=data))
        offset = self.stream.tell()
        self.stream.write(rec)
        self.metadata_count += 1
        self.metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))

    # ------------------------------------------------------------------- accounting
    def _gather(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offsets, channel ids, log times) of the open chunk's messages, from ``buf``."""
        offs = np.array(self.offs, dtype=np.int64)
        d8 = np.frombuffer(self.buf, dtype=np.uint8)
        try:
            cids = d8[(offs + 9)[:, None] + _ARANGE2].view('<u2')[:, 0].astype(np.int64)
            times = d8[(offs + 15)[:, None] + _ARANGE8].view('<u8')[:, 0]
        finally:
            del d8  # release the export of buf so that it can grow again
        return offs, cids, times

    def _account(self, cids: np.ndarray, times: np.ndarray) -> None:
        """Fold messages (in write order) into the statistics and the rosbag2 bookkeeping."""
        n = int(times.shape[0])
        if n == 0:
            return
        lo, hi = int(times.min()), int(times.max())
        if self.accounted == 0:
            self.chunk_lo, self.chunk_hi = lo, hi
        else:
            self.chunk_lo, self.chunk_hi = min(self.chunk_lo, lo), max(self.chunk_hi, hi)
        if self.message_count == 0:
            self.start_time, self.end_time = lo, hi
        else:
            self.start_time, self.end_time = min(self.start_time, lo), max(self.end_time, hi)
        self.message_count += n
        # SequentialWriter::write(): starting_time = min so far, duration = max(t - that)
        running = np.minimum.accumulate(times)
        if self.starting_time is not None:
            running = np.minimum(running, np.uint64(self.starting_time))
        self.duration = max(self.duration, int((times - running).max()))
        self.starting_time = int(running[-1])
        uniq, first = np.unique(cids, return_index=True)
        counts = np.bincount(cids)
        for cid in uniq[np.argsort(first, kind='stable')].tolist():
            self.channel_counts[cid] = self.channel_counts.get(cid, 0) + int(counts[cid])

    def account_pending(self) -> None:
        """Bring the statistics up to date with the open chunk (which stays open)."""
        if self.accounted < len(self.offs):
            _offs, cids, times = self._gather()
            k = self.accounted
            self._account(cids[k:], times[k:])
            self.accounted = len(self.offs)

    # ------------------------------------------------------------------------- chunks
    def maybe_finalize(self) -> None:
        if self.offs and len(self.buf) > self.chunk_size:
            self.finalize_chunk()

    def finalize_chunk(self) -> None:
        """Write the open chunk (if it has messages) and its message indexes."""
        if not self.offs:
            return
        buf = self.buf
        offs, cids, times = self._gather()
        k = self.accounted
        self._account(cids[k:], times[k:])
        usize = len(buf)
        crc = zlib.crc32(buf)
        data = self.compress(buf)
        comp = self.compression.encode()
        stream = self.stream
        chunk_start = stream.tell()
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(data),
                                self.chunk_lo, self.chunk_hi, usize, crc)
        stream.write(head + _U32.pack(len(comp)) + comp + _U64.pack(len(data)))
        stream.write(data)
        chunk_length = len(head) + 4 + len(comp) + 8 + len(data)
        # one MessageIndex per channel, in order of the channel's first message in the chunk
        uniq, first = np.unique(cids, return_index=True)
        index_offsets: Dict[int, int] = {}
        parts = []
        pos = chunk_start + chunk_length
        for cid in uniq[np.argsort(first, kind='stable')].tolist():
            sel = cids == cid
            pairs = np.empty((int(np.count_nonzero(sel)), 2), dtype='<u8')
            pairs[:, 0] = times[sel]
            pairs[:, 1] = offs[sel]
            body = pairs.tobytes()
            rec = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body)) + body
            index_offsets[cid] = pos
            pos += len(rec)
            parts.append(rec)
        index_data = b''.join(parts)
        stream.write(index_data)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=self.chunk_lo,
            message_end_time=self.chunk_hi,
            chunk_start_offset=chunk_start,
            chunk_length=chunk_length,
            message_index_offsets=index_offsets,
            message_index_length=len(index_data),
            compression=self.compression,
            compressed_size=len(data),
            uncompressed_size=usize,
        ))
        del buf[:]  # in place: write paths hold references to buf / offs
        self.offs.clear()
        self.accounted = 0

    # ------------------------------------------------------------------------- finish
    def finish(self) -> None:
        """Last chunk, DataEnd, summary (schemas, channels, statistics, chunk / attachment /
        metadata indexes, summary offsets), Footer and the closing magic."""
        self.finalize_chunk()
        stream = self.stream
        stream.write(_record(DataEnd(0)))
        summary_start = stream.tell()
        rb = RecordBuilder()
        offsets: List[SummaryOffset] = []

        def group(opcode: int, records: Iterable[Any]) -> None:
            start = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=rb.count - start))

        group(Opcode.SCHEMA, self.schemas.values())
        group(Opcode.CHANNEL, self.channels.values())
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0,
            channel_count=len(self.channels),
            channel_message_counts=self.channel_counts,
            chunk_count=len(self.chunk_indexes),
            message_count=self.message_count,
            message_end_time=self.end_time,
            message_start_time=self.start_time,
            metadata_count=self.metadata_count,
            schema_count=len(self.schemas),
        )])
        group(Opcode.CHUNK_INDEX, self.chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self.metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        footer_start = 0 if not summary else summary_start
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 8 + 8 + 4, footer_start,
                                     summary_offset_start), crc)
        stream.write(summary)
        stream.write(_record(Footer(summary_start=footer_start,
                                    summary_offset_start=summary_offset_start,
                                    summary_crc=crc)))
        stream.write(MCAP0_MAGIC)


class _Topic:
    __slots__ = ('channel_id', 'info')

    def __init__(self, channel_id: int, info: TopicInfo) -> None:
        self.channel_id = channel_id
        self.info = info


class BagWriter:
    """A rosbag2 (Jazzy, MCAP) bag writer.

    Usage::

        with BagWriter("runs/r1") as bag:
            bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos])
            bag.add_metadata("arm_ftc.config", {"config": yaml_text})
            bag.write("/joint_states", cdr_bytes, log_time_ns=t)
            bag.write_many([("/clock", clock_bytes, t), ("/joint_states", js_bytes, t)])

    ``offered_qos_profiles`` is a list of rclpy ``QoSProfile`` objects and/or dicts in
    rosbag2's form (``{"history": "keep_last", "depth": 10, "reliability": "reliable", ...}``;
    missing keys take rmw's default profile), a single such profile, or None (empty list).

    The writer is thread-safe, a context manager, and :meth:`close` is idempotent.  Until
    :meth:`close` the file has no summary; :meth:`flush` writes the open chunk so that a
    killed process loses at most what was written after the last flush (see
    :func:`arm_ftc.bag.recover.recover`).
    """

    def __init__(
        self,
        directory: Union[str, os.PathLike],
        *,
        compression: Optional[str] = 'zstd',
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: Optional[Mapping[str, str]] = None,
        ros_distro: str = 'jazzy',
        overwrite: bool = False,
    ) -> None:
        comp_key = (compression or 'none').lower()
        if comp_key not in _COMPRESSION:
            raise ValueError(f'compression must be one of lz4, zstd, none; got {compression!r}')
        self.directory = Path(directory)
        base = self.directory.resolve().name
        self.mcap_path = self.directory / f'{base}_0.mcap'
        self.metadata_path = self.directory / 'metadata.yaml'
        if self.directory.exists():
            if not self.directory.is_dir():
                raise NotADirectoryError(str(self.directory))
            leftovers = [p for p in (self.mcap_path, self.metadata_path) if p.exists()]
            if leftovers and not overwrite:
                raise FileExistsError(f'bag already exists in {self.directory}')
            for p in leftovers:
                p.unlink()
        else:
            self.directory.mkdir(parents=True)

        self._lock = threading.RLock()
        self._closed = False
        self._topics: Dict[str, _Topic] = {}
        self._channel_ids: Dict[str, int] = {}   # topic -> channel id (the write fast path)
        self._schemas: Dict[str, int] = {}
        self._info = BagInfo(
            relative_file_path=self.mcap_path.name,
            custom_data={str(k): str(v) for k, v in (custom_data or {}).items()},
            ros_distro=ros_distro,
        )
        self._stream = open(self.mcap_path, 'wb')
        try:
            self._mcap = _McapFile(self._stream, int(chunk_size), _COMPRESSION[comp_key])
        except ImportError as exc:
            self._stream.close()
            self.mcap_path.unlink()
            raise ValueError(
                f"compression {compression!r} needs an extra Python module ({exc}); "
                "use compression='lz4' or 'none'") from exc
        # the write fast path: the open chunk's buffer and offsets (cleared in place)
        self._buf = self._mcap.buf
        self._offs_append = self._mcap.offs.append
        self._chunk_limit = self._mcap.chunk_size
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        # SequentialWriter::open(): init_metadata(); storage_->update_metadata(metadata_)
        self._write_rosbag2_record()

    # ------------------------------------------------------------------ context management
    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError('bag writer is closed')

    # ------------------------------------------------------------------------------ topics
    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Union[None, QosLike, Iterable[QosLike]] = None,
        *,
        serialization_format: str = 'cdr',
        type_description_hash: Optional[str] = None,
        definition: Optional[str] = None,
        definition_encoding: str = 'ros2msg',
    ) -> int:
        """Register a topic (idempotent for the same name); returns its MCAP channel id.

        ``definition``/``type_description_hash`` default to what the installed interface
        files give (:mod:`arm_ftc.bag.definitions`); pass them to copy another bag's values.
        """
        type_name = definitions.normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self._topics:
                t = self._topics[name]
                if t.info.type != type_name:
                    raise ValueError(f'topic {name!r} already added with type {t.info.type!r}')
                return t.channel_id
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if definition is None:
                    try:
                        definition = definitions.message_definition(type_name)
                    except definitions.DefinitionNotFoundError:
                        # rosbag2: "Message definition ... not found. ... left empty in bag."
                        warnings.warn(f'message definition for {type_name} not found; '
                                      'schema left empty', RuntimeWarning, stacklevel=2)
                        definition, definition_encoding = '', 'unknown'
                schema_id = self._mcap.add_schema(
                    name=type_name, encoding=definition_encoding,
                    data=definition.encode('utf-8'))
                self._schemas[type_name] = schema_id
            if type_description_hash is None:
                type_description_hash = definitions.type_description_hash(type_name) or ''
            profiles = qos_profiles_to_list(offered_qos_profiles)
            channel_id = self._mcap.add_channel(
                topic=name,
                message_encoding=serialization_format,
                schema_id=schema_id,
                metadata={
                    'offered_qos_profiles': serialize_qos_profiles(profiles),
                    'topic_type_hash': type_description_hash,
                },
            )
            info = TopicInfo(name=name, type=type_name,
                             serialization_format=serialization_format,
                             offered_qos_profiles=profiles,
                             type_description_hash=type_description_hash)
            self._topics[name] = _Topic(channel_id, info)
            self._channel_ids[name] = channel_id
            return channel_id

    @property
    def topics(self) -> Dict[str, str]:
        """topic name -> type name, in the order added."""
        return {n: t.info.type for n, t in self._topics.items()}

    # ---------------------------------------------------------------------------- messages
    @staticmethod
    def _checked_head(cid: int, size: int, log_time_ns, publish_time_ns, sequence) -> bytes:
        """The slow path of the message header: convert and validate like ``int()`` does."""
        t = int(log_time_ns)
        p = t if publish_time_ns is None else int(publish_time_ns)
        if t < 0 or p < 0:
            raise ValueError('MCAP timestamps must be non-negative nanoseconds')
        return _MESSAGE_PACK(Opcode.MESSAGE, _MESSAGE_FIXED + size, cid, int(sequence), t, p)

    def _unknown_topic(self, topic: str, log_time_ns, publish_time_ns) -> None:
        self._check_open()
        self._checked_head(0, 0, log_time_ns, publish_time_ns, 0)  # bad times first, as ever
        raise KeyError(f'Failed to write on topic {topic!r}. '
                       'Call add_topic() before first write.')

    def write(
        self,
        topic: str,
        serialized_cdr_bytes: Union[bytes, bytearray, memoryview],
        log_time_ns: int,
        publish_time_ns: Optional[int] = None,
        *,
        sequence: int = 0,
    ) -> None:
        """Write one serialized message; ``publish_time_ns`` defaults to ``log_time_ns``."""
        data = serialized_cdr_bytes
        if data.__class__ is not bytes and data.__class__ is not bytearray:
            data = _as_bytes(data)
        with self._lock:
            cid = self._channel_ids.get(topic)  # emptied by close()
            if cid is None:
                self._unknown_topic(topic, log_time_ns, publish_time_ns)
            try:
                head = _MESSAGE_PACK(5, 22 + len(data), cid, sequence, log_time_ns,
                                     log_time_ns if publish_time_ns is None else publish_time_ns)
            except struct.error:
                head = self._checked_head(cid, len(data), log_time_ns, publish_time_ns, sequence)
            buf = self._buf
            self._offs_append(len(buf))
            buf += head
            buf += data
            if len(buf) > self._chunk_limit:
                self._mcap.finalize_chunk()

    def write_many(self, rows: Iterable[Tuple[str, Union[bytes, bytearray, memoryview], int]]
                   ) -> int:
        """Write ``(topic, serialized_cdr_bytes, log_time_ns)`` rows in order (publish time =
        log time, sequence 0); the same as calling :meth:`write` for each row, but cheaper.
        Returns the number of rows written.  A bad row raises like :meth:`write`, after the
        rows before it were written."""
        n = 0
        with self._lock:
            self._check_open()
            mcap = self._mcap
            buf, append, limit = self._buf, self._offs_append, self._chunk_limit
            channel_ids = self._channel_ids
            pack = _MESSAGE_PACK
            for topic, data, t in rows:
                cid = channel_ids.get(topic)
                if cid is None:
                    self._unknown_topic(topic, t, None)
                if data.__class__ is not bytes and data.__class__ is not bytearray:
                    data = _as_bytes(data)
                try:
                    head = pack(5, 22 + len(data), cid, 0, t, t)
                except struct.error:
                    head = self._checked_head(cid, len(data), t, None, 0)
                append(len(buf))
                buf += head
                buf += data
                n += 1
                if len(buf) > limit:
                    mcap.finalize_chunk()  # clears buf and offs in place
        return n

    def _sync_info(self) -> BagInfo:
        """Bring :attr:`_info` up to date (caller holds the lock)."""
        mcap = self._mcap
        mcap.account_pending()
        info = self._info
        if mcap.starting_time is not None:
            info.starting_time_ns = mcap.starting_time
            info.duration_ns = mcap.duration
        info.message_count = mcap.message_count
        counts = mcap.channel_counts
        for t in self._topics.values():
            t.info.message_count = counts.get(t.channel_id, 0)
        info.topics = [t.info for t in self._topics.values()]
        return info

    # ---------------------------------------------------------------------------- metadata
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record (e.g. the run's resolved configuration)."""
        if name == ROSBAG2_METADATA_NAME:
            raise ValueError("the 'rosbag2' metadata record is reserved for the bag metadata")
        for k, v in data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError('metadata keys and values must be str '
                                f'(got {type(k).__name__}: {type(v).__name__})')
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, dict(data))

    def _write_rosbag2_record(self) -> None:
        info = self._sync_info()
        self._mcap.add_metadata(ROSBAG2_METADATA_NAME,
                                {ROSBAG2_METADATA_KEY: info.serialized_metadata()})

    @property
    def info(self) -> BagInfo:
        """The bag metadata as it stands (what ``metadata.yaml`` will hold on close)."""
        with self._lock:
            return self._sync_info()

    # ------------------------------------------------------------------------ flush / close
    def flush(self, fsync: bool = False) -> None:
        """Write the chunk in progress and flush the file (no summary is written)."""
        with self._lock:
            self._check_open()
            self._mcap.finalize_chunk()
            self._stream.flush()
            if fsync:
                os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._channel_ids = {}  # write() sees an unknown topic, then the closed writer
            try:
                # SequentialWriter::close(): finalize_metadata(); storage_->update_metadata()
                self._write_rosbag2_record()
                self._mcap.finish()
            finally:
                self._stream.close()
            text = self._info.metadata_yaml()
            tmp = self.metadata_path.with_name(self.metadata_path.name + '.tmp')
            with open(tmp, 'w', encoding='utf-8', newline='\n') as f:
                f.write(text)
            os.replace(tmp, self.metadata_path)

"""Read rosbag2 MCAP bags: generic (rclpy) iteration and a fast numpy path for big topics.

* :func:`read_bag` -- ``(topic, type_name, log_time_ns, message)`` with messages deserialised by
  ``rclpy.serialization.deserialize_message`` (rclpy is imported on first use only);
* :func:`read_raw` -- the same with the raw CDR bytes (plus publish time);
* :func:`bag_metadata` / :func:`bag_metadata_records` -- the MCAP Metadata records;
* :func:`read_topic_arrays` -- decodes whole topics of ``sensor_msgs/msg/JointState``,
  ``std_msgs/msg/Float64MultiArray`` or ``rosgraph_msgs/msg/Clock`` straight from the chunk
  bytes into numpy arrays, using the chunk and message indexes, without rclpy.  All messages of
  a topic whose layout (frame_id, names, array lengths) equals the first message's are decoded
  in a vectorised way; others are decoded one by one.

A path may be a bag directory (its ``metadata.yaml`` lists the files; without it every
``*.mcap`` in the directory is read) or an ``.mcap`` file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import struct
from typing import (
    Any,
    Callable,
    Dict,
    Iterable,
    Iterator,
    List,
    NamedTuple,
    Optional,
    Tuple,
    Union,
)

from mcap.reader import make_reader
import numpy as np

from .metadata import read_metadata_yaml

__all__ = [
    'BagMessage',
    'RawMessage',
    'TopicArrays',
    'bag_files',
    'read_bag',
    'read_raw',
    'bag_metadata',
    'bag_metadata_records',
    'bag_topics',
    'read_topic_arrays',
    'decode_joint_state',
    'decode_float64_multi_array',
    'decode_clock',
]

PathLike = Union[str, os.PathLike]


class BagMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    message: Any


class RawMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int


def bag_files(path: PathLike) -> List[Path]:
    """The MCAP files of a bag directory (in ``metadata.yaml`` order) or ``[path]`` for a file."""
    p = Path(path)
    if p.is_dir():
        meta = p / 'metadata.yaml'
        if meta.is_file():
            info = read_metadata_yaml(meta)
            files = [p / rel for rel in info.get('relative_file_paths') or []]
            if files:
                return files
        files = sorted(p.glob('*.mcap'))
        if not files:
            raise FileNotFoundError(f'no .mcap file in {p}')
        return files
    if p.is_file():
        return [p]
    raise FileNotFoundError(str(p))


_msg_classes: Dict[str, type] = {}


def _message_class(type_name: str) -> type:
    cls = _msg_classes.get(type_name)
    if cls is None:
        import importlib

        parts = type_name.split('/')
        if len(parts) == 2:
            parts = [parts[0], 'msg', parts[1]]
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        cls = getattr(module, parts[2])
        _msg_classes[type_name] = cls
    return cls


def _summary(reader, path: Path):
    """The summary of an MCAP file, or a clear error for a file whose writer never finished."""
    try:
        summary = reader.get_summary()
    except Exception as exc:  # no footer: torn tail or killed writer
        raise ValueError(f'{path} is not a finished MCAP file ({exc}); '
                         'recover it with arm_ftc.bag.recover') from exc
    if summary is None:
        raise ValueError(f'{path} has no summary section; recover it with arm_ftc.bag.recover')
    return summary


def _iter_file(path: Path, topics: Optional[Iterable[str]]):
    with open(path, 'rb') as f:
        reader = make_reader(f)
        _summary(reader, path)
        yield from reader.iter_messages(topics=None if topics is None else list(topics),
                                        log_time_order=True)


def read_raw(path: PathLike, topics: Optional[Iterable[str]] = None) -> Iterator[RawMessage]:
    """Iterate raw messages in log-time order: ``(topic, type_name, log_time_ns, data,
    publish_time_ns)``."""
    topics = None if topics is None else ([topics] if isinstance(topics, str) else list(topics))
    for file in bag_files(path):
        for schema, channel, message in _iter_file(file, topics):
            yield RawMessage(channel.topic, schema.name if schema else '', message.log_time,
                             message.data, message.publish_time)


def read_bag(path: PathLike, topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
    """Iterate ``(topic, type_name, log_time_ns, message)`` in log-time order."""
    from rclpy.serialization import deserialize_message  # lazy: rclpy is heavy

    for raw in read_raw(path, topics):
        cls = _message_class(raw.type_name)
        yield BagMessage(raw.topic, raw.type_name, raw.log_time_ns,
                         deserialize_message(raw.data, cls))


def bag_metadata_records(path: PathLike) -> List[Tuple[str, Dict[str, str]]]:
    """All MCAP Metadata records ``(name, {key: value})`` in file order."""
    out: List[Tuple[str, Dict[str, str]]] = []
    for file in bag_files(path):
        with open(file, 'rb') as f:
            for rec in make_reader(f).iter_metadata():
                out.append((rec.name, dict(rec.metadata)))
    return out


def bag_metadata(path: PathLike) -> Dict[str, Dict[str, str]]:
    """MCAP Metadata records by name; for a repeated name the last one wins (as in rosbag2)."""
    return {name: data for name, data in bag_metadata_records(path)}


def bag_topics(path: PathLike) -> Dict[str, Dict[str, Any]]:
    """topic -> {type, message_encoding, metadata, message_count} from the MCAP summary."""
    out: Dict[str, Dict[str, Any]] = {}
    for file in bag_files(path):
        with open(file, 'rb') as f:
            summary = _summary(make_reader(f), file)
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            entry = out.setdefault(ch.topic, {
                'type': schema.name if schema else '',
                'message_encoding': ch.message_encoding,
                'metadata': dict(ch.metadata),
                'message_count': 0,
            })
            entry['message_count'] += counts.get(cid, 0)
    return out


# ===================================================================== scalar CDR decoders


def _align(off: int, n: int) -> int:
    """Align an absolute buffer offset to n relative to the CDR body (which starts at 4)."""
    return off + ((-(off - 4)) % n)


def _read_string(b, off: int) -> Tuple[str, int]:
    off = _align(off, 4)
    (n,) = struct.unpack_from('<I', b, off)
    off += 4
    s = bytes(b[off:off + n - 1]).decode('utf-8') if n else ''
    return s, off + n


def _read_doubles(b, off: int) -> Tuple[np.ndarray, int, int]:
    """(values, offset of the count field, offset after the data)."""
    off = _align(off, 4)
    count_off = off
    (n,) = struct.unpack_from('<I', b, off)
    off += 4
    if n:
        off = _align(off, 8)
        vals = np.frombuffer(b, dtype='<f8', count=n, offset=off).copy()
        off += 8 * n
    else:
        vals = np.empty(0, dtype='<f8')
    return vals, count_off, off


def decode_joint_state(b) -> Dict[str, Any]:
    """Decode a JointState CDR buffer; also returns the layout offsets (``_layout``)."""
    sec, nsec = struct.unpack_from('<iI', b, 4)
    frame_id, off = _read_string(b, 12)
    off = _align(off, 4)
    (n_names,) = struct.unpack_from('<I', b, off)
    off += 4
    names = []
    for _ in range(n_names):
        s, off = _read_string(b, off)
        names.append(s)
    pos, pc, off = _read_doubles(b, off)
    vel, vc, off = _read_doubles(b, off)
    eff, ec, off = _read_doubles(b, off)
    return {
        'stamp_ns': sec * 1_000_000_000 + nsec,
        'frame_id': frame_id,
        'names': names,
        'position': pos,
        'velocity': vel,
        'effort': eff,
        '_layout': {'sig': (12, pc),
                    'arrays': (('position', pc, len(pos)), ('velocity', vc, len(vel)),
                               ('effort', ec, len(eff))),
                    'end': off},
    }


def decode_float64_multi_array(b) -> Dict[str, Any]:
    (n_dims,) = struct.unpack_from('<I', b, 4)
    off = 8
    dims = []
    for _ in range(n_dims):
        label, off = _read_string(b, off)
        off = _align(off, 4)
        size, stride = struct.unpack_from('<II', b, off)
        off += 8
        dims.append((label, size, stride))
    off = _align(off, 4)
    (data_offset,) = struct.unpack_from('<I', b, off)
    off += 4
    data, dc, off = _read_doubles(b, off)
    return {
        'dims': dims,
        'data_offset': data_offset,
        'data': data,
        '_layout': {'sig': (4, dc), 'arrays': (('data', dc, len(data)),),
                    'end': off},
    }


def decode_clock(b) -> Dict[str, Any]:
    sec, nsec = struct.unpack_from('<iI', b, 4)
    return {'stamp_ns': sec * 1_000_000_000 + nsec,
            '_layout': {'sig': (4, 4), 'arrays': (), 'end': 12}}


_DECODERS: Dict[str, Callable[[Any], Dict[str, Any]]] = {
    'sensor_msgs/msg/JointState': decode_joint_state,
    'std_msgs/msg/Float64MultiArray': decode_float64_multi_array,
    'rosgraph_msgs/msg/Clock': decode_clock,
}


# ========================================================================== fast topic reader


@dataclass
class TopicArrays:
    """A whole topic as arrays (N = number of messages, in log-time order).

    ``arrays`` holds ``position``/``velocity``/``effort`` (N, J) for JointState, ``data``
    (N, M) for Float64MultiArray, nothing for Clock.  ``stamp_ns`` is the header stamp
    (JointState) or the clock value (Clock), None for Float64MultiArray.  ``names`` are the
    joint names / dimension labels of the first message; ``info`` has ``frame_id`` or
    ``dims``/``data_offset``.  ``arrays[k]`` is also reachable as ``result[k]``.
    """

    topic: str
    type_name: str
    log_time_ns: np.ndarray
    stamp_ns: Optional[np.ndarray]
    arrays: Dict[str, np.ndarray] = field(default_factory=dict)
    names: List[str] = field(default_factory=list)
    info: Dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(data)
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    raise ValueError(f'unsupported chunk compression {compression!r}')


def _chunk_records(buf: bytes) -> Tuple[str, bytes, int]:
    """Parse a Chunk record (with its 9-byte opcode/length prefix) -> (compression, data, size)."""
    off = 9 + 8 + 8
    (usize,) = struct.unpack_from('<Q', buf, off)
    off += 8 + 4
    (clen,) = struct.unpack_from('<I', buf, off)
    off += 4
    compression = buf[off:off + clen].decode()
    off += clen
    (rlen,) = struct.unpack_from('<Q', buf, off)
    off += 8
    return compression, buf[off:off + rlen], usize


def _scan_chunk(data: bytes, channel_id: int) -> np.ndarray:
    """(log_time, offset) pairs of a channel's messages by walking the chunk's records."""
    out = []
    off, n = 0, len(data)
    while off + 9 <= n:
        op, length = struct.unpack_from('<BQ', data, off)
        if op == 0x05:
            cid, _seq, t = struct.unpack_from('<HIQ', data, off + 9)
            if cid == channel_id:
                out.append((t, off))
        off += 9 + length
    return np.asarray(out, dtype=np.uint64).reshape(-1, 2)


def _u32(rows: np.ndarray, off: int) -> np.ndarray:
    return np.ascontiguousarray(rows[:, off:off + 4]).view('<u4')[:, 0]


def _message_index(f, buf: bytes, chunk_start: int, offset: int) -> np.ndarray:
    """(log_time, offset) pairs of one MessageIndex record at absolute file ``offset``."""
    rel = offset - chunk_start
    if rel < 0 or rel + 15 > len(buf):
        f.seek(offset)
        head = f.read(15)
        (n,) = struct.unpack_from('<I', head, 11)
        body = f.read(n)
        return np.frombuffer(body, dtype='<u8').reshape(-1, 2)
    (n,) = struct.unpack_from('<I', buf, rel + 11)
    if rel + 15 + n > len(buf):
        f.seek(offset + 15)
        return np.frombuffer(f.read(n), dtype='<u8').reshape(-1, 2)
    return np.frombuffer(buf, dtype='<u8', count=n // 8, offset=rel + 15).reshape(-1, 2)


def _fields_from_rows(type_name: str, lay: Dict[str, Any],
                      rows: np.ndarray) -> Dict[str, np.ndarray]:
    """Vectorised decode of equal-layout payload rows (n, L) uint8."""
    out: Dict[str, np.ndarray] = {}
    if type_name != 'std_msgs/msg/Float64MultiArray':
        sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
        out['stamp_ns'] = sec * 1_000_000_000 + _u32(rows, 8).astype(np.int64)
    for name, coff, cnt in lay['arrays']:
        if cnt == 0:  # an empty sequence, e.g. the effort of desired_joint_states
            out[name] = np.empty((rows.shape[0], 0))
            continue
        d0 = _align(coff + 4, 8)
        out[name] = np.ascontiguousarray(rows[:, d0:d0 + 8 * cnt]).view('<f8').reshape(-1, cnt)
    return out


def _fields_from_decoded(type_name: str, topic: str, first: Dict[str, Any],
                         dec: Dict[str, Any]) -> Dict[str, Any]:
    if type_name == 'sensor_msgs/msg/JointState' and dec['names'] != first['names']:
        raise ValueError(f'joint names change within {topic!r}: not one array')
    if type_name == 'std_msgs/msg/Float64MultiArray' and dec['dims'] != first['dims']:
        raise ValueError(f'the array layout changes within {topic!r}: not one array')
    out: Dict[str, Any] = {}
    if 'stamp_ns' in dec:
        out['stamp_ns'] = dec['stamp_ns']
    for name, _coff, cnt in first['_layout']['arrays']:
        if dec[name].shape[0] != cnt:
            raise ValueError(f'{name} length changes within {topic!r}: not one array')
        out[name] = dec[name]
    return out


def read_topic_arrays(path: PathLike, topic: str) -> TopicArrays:
    """Decode one JointState / Float64MultiArray / Clock topic into numpy arrays (no rclpy).

    Messages come out in log-time order (as :func:`read_bag` yields them).
    """
    type_name: Optional[str] = None
    first: Optional[Dict[str, Any]] = None
    first_bytes = b''
    log_parts: List[np.ndarray] = []
    fast_parts: List[Tuple[np.ndarray, Dict[str, np.ndarray]]] = []  # (global idx, fields)
    slow_parts: List[Tuple[int, Dict[str, Any]]] = []
    total = 0

    for file in bag_files(path):
        with open(file, 'rb') as f:
            summary = _summary(make_reader(f), file)
            channel_ids = [cid for cid, ch in summary.channels.items() if ch.topic == topic]
            if not channel_ids:
                continue
            for cid in channel_ids:
                schema = summary.schemas.get(summary.channels[cid].schema_id)
                tn = schema.name if schema else ''
                if type_name is not None and tn != type_name:
                    raise ValueError(f'topic {topic!r} has several types')
                type_name = tn
            decoder = _DECODERS.get(type_name)
            if decoder is None:
                raise NotImplementedError(
                    f'{topic!r} is a {type_name!r}; arrays are read from {sorted(_DECODERS)}')
            for ci in summary.chunk_indexes:
                mio = ci.message_index_offsets
                present = [c for c in channel_ids if c in mio] if mio else channel_ids
                if not present:
                    continue
                f.seek(ci.chunk_start_offset)
                buf = f.read(ci.chunk_length + (ci.message_index_length if mio else 0))
                compression, comp, usize = _chunk_records(buf)
                data = _decompress(compression, comp, usize)
                if mio:
                    idx_list = [_message_index(f, buf, ci.chunk_start_offset, mio[c])
                                for c in present]
                else:
                    idx_list = [_scan_chunk(data, c) for c in present]
                idx = idx_list[0] if len(idx_list) == 1 else np.concatenate(idx_list)
                n = idx.shape[0]
                if n == 0:
                    continue
                if len(idx_list) > 1:
                    idx = idx[np.argsort(idx[:, 1], kind='stable')]
                offs = idx[:, 1].astype(np.int64)
                d8 = np.frombuffer(data, dtype=np.uint8)
                rec_len = np.ascontiguousarray(
                    d8[offs[:, None] + np.arange(1, 9)]).view('<u8')[:, 0].astype(np.int64)
                plen = rec_len - 22  # channel id, sequence, log time, publish time
                pstart = offs + 31   # 9 byte record header + 22
                log_parts.append(idx[:, 0].astype(np.int64))
                if first is None:
                    s0 = int(pstart[0])
                    first_bytes = bytes(data[s0:s0 + int(plen[0])])
                    first = decoder(first_bytes)
                lay = first['_layout']
                L = len(first_bytes)
                fast = np.flatnonzero(plen == L)
                if fast.size:
                    rows = np.lib.stride_tricks.sliding_window_view(d8, L)[pstart[fast]]
                    ok = np.ones(fast.size, dtype=bool)
                    a, b = lay['sig']  # frame_id + names (JointState), dims (MultiArray)
                    if b > a:
                        ref = np.frombuffer(first_bytes, dtype=np.uint8)[a:b]
                        ok &= (rows[:, a:b] == ref).all(axis=1)
                    for _name, coff, cnt in lay['arrays']:
                        ok &= _u32(rows, coff) == cnt
                    if not ok.all():
                        rows = rows[ok]
                        fast = fast[ok]
                    fast_parts.append((total + fast, _fields_from_rows(type_name, lay, rows)))
                is_fast = np.zeros(n, dtype=bool)
                is_fast[fast] = True
                for i in np.flatnonzero(~is_fast):
                    s, e = int(pstart[i]), int(pstart[i] + plen[i])
                    slow_parts.append((total + int(i), _fields_from_decoded(
                        type_name, topic, first, decoder(bytes(data[s:e])))))
                total += n

    if type_name is None:
        raise KeyError(f'topic {topic!r} not in bag')
    log_time = np.concatenate(log_parts) if log_parts else np.empty(0, dtype=np.int64)
    stamp: Optional[np.ndarray] = None
    arrays: Dict[str, np.ndarray] = {}
    names: List[str] = []
    info: Dict[str, Any] = {}
    if first is not None:
        lay = first['_layout']
        if type_name != 'std_msgs/msg/Float64MultiArray':
            stamp = np.empty(total, dtype=np.int64)
        for name, _coff, cnt in lay['arrays']:
            arrays[name] = np.empty((total, cnt), dtype=np.float64)
        for gidx, flds in fast_parts:
            if stamp is not None:
                stamp[gidx] = flds['stamp_ns']
            for name in arrays:
                arrays[name][gidx] = flds[name]
        for gi, flds in slow_parts:
            if stamp is not None:
                stamp[gi] = flds['stamp_ns']
            for name in arrays:
                arrays[name][gi] = flds[name]
        if type_name == 'sensor_msgs/msg/JointState':
            names = list(first['names'])
            info['frame_id'] = first['frame_id']
        elif type_name == 'std_msgs/msg/Float64MultiArray':
            names = [d[0] for d in first['dims']]
            info['dims'] = list(first['dims'])
            info['data_offset'] = first['data_offset']
    elif type_name != 'std_msgs/msg/Float64MultiArray':
        stamp = np.empty(0, dtype=np.int64)
    if log_time.shape[0] > 1 and np.any(np.diff(log_time) < 0):
        order = np.argsort(log_time, kind='stable')
        log_time = log_time[order]
        if stamp is not None:
            stamp = stamp[order]
        arrays = {k: v[order] for k, v in arrays.items()}
    return TopicArrays(topic, type_name, log_time, stamp, arrays, names, info)

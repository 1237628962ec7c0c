"""Exact, deterministic CDR (XCDR1, little endian) encoding of ROS 2 messages.

Why this exists: in the rclpy Jazzy wheels, ``rclpy.serialization.serialize_message`` returns a
buffer a few bytes longer than the CDR payload (e.g. 76 bytes for a JointState whose payload is
72), and both the surplus and the alignment padding hold uninitialised memory.  Such bytes make
bags differ from run to run and are rejected by strict CDR readers.  What a raw subscription
(``create_subscription(..., raw=True)``) delivers is the exact payload with zeroed padding; the
functions here produce exactly those bytes (checked in ``test/test_bag.py`` against a raw
subscription), so tests and offline tools can write well-formed bags without DDS.

Layout rules (the ones rmw_fastrtps / Fast-CDR use for ROS 2 ``cdr``):

* a 4 byte encapsulation header ``00 01 00 00`` (CDR_LE, options 0);
* every primitive is aligned to ``min(size, 8)`` relative to the *body*, i.e. to the byte after
  the encapsulation header; padding bytes are zero;
* strings: ``uint32`` length including the terminating NUL, the UTF-8 bytes, NUL;
* sequences: ``uint32`` element count then the elements; fixed arrays: the elements only;
* no padding after the last member (the payload ends where the data ends).

:func:`serialize` handles any message built from primitives, strings, nested messages, arrays
and sequences (not ``wstring``).  :func:`joint_state`, :func:`float64_multi_array` and
:func:`clock` are fast special cases used to synthesise large bags.
"""

from __future__ import annotations

import importlib
import struct
from typing import Any, Iterable, List, Sequence, Tuple

import numpy as np

__all__ = [
    'ENCAPSULATION_CDR_LE',
    'serialize',
    'joint_state',
    'float64_multi_array',
    'clock',
    'split_ns',
]

ENCAPSULATION_CDR_LE = b'\x00\x01\x00\x00'

# typename -> (struct code, size)
_PRIMITIVES = {
    'boolean': ('?', 1),
    'octet': ('B', 1),
    'char': ('B', 1),
    'uint8': ('B', 1),
    'int8': ('b', 1),
    'int16': ('h', 2),
    'uint16': ('H', 2),
    'short': ('h', 2),
    'unsigned short': ('H', 2),
    'int32': ('i', 4),
    'uint32': ('I', 4),
    'long': ('i', 4),
    'unsigned long': ('I', 4),
    'float': ('f', 4),
    'int64': ('q', 8),
    'uint64': ('Q', 8),
    'long long': ('q', 8),
    'unsigned long long': ('Q', 8),
    'double': ('d', 8),
}
_NP_DTYPES = {
    'boolean': '?', 'octet': 'u1', 'char': 'u1', 'uint8': 'u1', 'int8': 'i1',
    'int16': '<i2', 'uint16': '<u2', 'short': '<i2', 'unsigned short': '<u2',
    'int32': '<i4', 'uint32': '<u4', 'long': '<i4', 'unsigned long': '<u4', 'float': '<f4',
    'int64': '<i8', 'uint64': '<u8', 'long long': '<i8', 'unsigned long long': '<u8',
    'double': '<f8',
}


class _Buf:
    """Growing byte buffer that aligns relative to the CDR body start (offset 4)."""

    __slots__ = ('b',)

    def __init__(self) -> None:
        self.b = bytearray(ENCAPSULATION_CDR_LE)

    def align(self, n: int) -> None:
        pad = (-(len(self.b) - 4)) % n
        if pad:
            self.b += b'\x00' * pad

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += struct.pack('<I', v)

    def string(self, s: str) -> None:
        data = s.encode('utf-8') if isinstance(s, str) else bytes(s)
        self.u32(len(data) + 1)
        self.b += data
        self.b += b'\x00'


def _import_type(namespaced) -> type:
    module = importlib.import_module('.'.join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _prim_scalar(buf: _Buf, typename: str, value: Any) -> None:
    code, size = _PRIMITIVES[typename]
    buf.align(size)
    if typename in ('octet', 'char') and isinstance(value, (bytes, bytearray, str)):
        value = value.encode('latin-1')[0] if isinstance(value, str) else value[0]
    buf.b += struct.pack('<' + code, value)


def _prim_many(buf: _Buf, typename: str, values: Any) -> None:
    _code, size = _PRIMITIVES[typename]
    n = len(values)
    if n == 0:
        return
    buf.align(size)
    if typename in ('octet', 'char'):
        if isinstance(values, (bytes, bytearray)):
            buf.b += bytes(values)
            return
        if isinstance(values, list) and values and isinstance(values[0], (bytes, bytearray)):
            buf.b += b''.join(bytes(v) for v in values)
            return
    buf.b += np.asarray(values, dtype=_NP_DTYPES[typename]).tobytes()


def _encode_value(buf: _Buf, slot_type, value: Any) -> None:
    from rosidl_parser import definition as d

    if isinstance(slot_type, d.BasicType):
        _prim_scalar(buf, slot_type.typename, value)
    elif isinstance(slot_type, d.AbstractWString):
        raise NotImplementedError('wstring fields are not supported')
    elif isinstance(slot_type, d.AbstractString):
        buf.string(value)
    elif isinstance(slot_type, d.NamespacedType):
        _encode_struct(buf, value)
    elif isinstance(slot_type, d.AbstractNestedType):  # Array or (bounded/unbounded) sequence
        vt = slot_type.value_type
        if isinstance(slot_type, d.AbstractSequence):
            buf.u32(len(value))
        if isinstance(vt, d.BasicType):
            _prim_many(buf, vt.typename, value)
        else:
            for item in value:
                _encode_value(buf, vt, item)
    else:  # pragma: no cover - rosidl adds no other kinds
        raise TypeError(f'unsupported field type {slot_type!r}')


def _encode_struct(buf: _Buf, msg: Any) -> None:
    cls = type(msg)
    slots = [s for s in cls.__slots__ if s != '_check_fields']
    if not slots:  # rosidl's placeholder member of an empty structure
        buf.b += b'\x00'
        return
    for slot, slot_type in zip(slots, cls.SLOT_TYPES):
        _encode_value(buf, slot_type, getattr(msg, slot))


def serialize(msg: Any) -> bytes:
    """Exact CDR payload of an rclpy message instance (zero padding, no trailing bytes)."""
    buf = _Buf()
    _encode_struct(buf, msg)
    return bytes(buf.b)


# --------------------------------------------------------------------------- fast special cases

def split_ns(t_ns: int) -> Tuple[int, int]:
    """ns -> (sec, nanosec) as builtin_interfaces/Time stores it (nanosec in [0, 1e9))."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return sec, nsec


def _pad(n: int) -> bytes:
    return b'\x00' * n


def _strings(off: int, strings: Sequence[str]) -> Tuple[bytes, int]:
    """Encode a sequence<string> starting at body offset ``off`` (count included)."""
    parts: List[bytes] = []
    p = (-off) % 4
    parts.append(_pad(p))
    off += p
    parts.append(struct.pack('<I', len(strings)))
    off += 4
    for s in strings:
        data = s.encode('utf-8')
        p = (-off) % 4
        parts.append(_pad(p))
        off += p
        parts.append(struct.pack('<I', len(data) + 1) + data + b'\x00')
        off += 4 + len(data) + 1
    return b''.join(parts), off


def _doubles(off: int, values: Any) -> Tuple[bytes, int]:
    """Encode a sequence<double> at body offset ``off``."""
    arr = np.asarray(values, dtype='<f8').ravel()
    p = (-off) % 4
    out = _pad(p) + struct.pack('<I', arr.size)
    off += p + 4
    if arr.size:
        p = (-off) % 8
        out += _pad(p) + arr.tobytes()
        off += p + 8 * arr.size
    return out, off


def joint_state(stamp_ns: int, names: Sequence[str], position: Any = (), velocity: Any = (),
                effort: Any = (), frame_id: str = '') -> bytes:
    """CDR of a sensor_msgs/msg/JointState, byte-identical to what DDS delivers."""
    sec, nsec = split_ns(stamp_ns)
    fid = frame_id.encode('utf-8')
    head = struct.pack('<iiI', sec, nsec, len(fid) + 1) + fid + b'\x00'
    off = len(head)
    names_b, off = _strings(off, names)
    pos_b, off = _doubles(off, position)
    vel_b, off = _doubles(off, velocity)
    eff_b, off = _doubles(off, effort)
    return ENCAPSULATION_CDR_LE + head + names_b + pos_b + vel_b + eff_b


def float64_multi_array(data: Any, dims: Iterable[Tuple[str, int, int]] = (),
                        data_offset: int = 0) -> bytes:
    """CDR of a std_msgs/msg/Float64MultiArray; ``dims`` are (label, size, stride) triples."""
    dims = list(dims)
    parts = [struct.pack('<I', len(dims))]
    off = 4
    for label, size, stride in dims:
        lb = label.encode('utf-8')
        p = (-off) % 4
        parts.append(_pad(p) + struct.pack('<I', len(lb) + 1) + lb + b'\x00')
        off += p + 4 + len(lb) + 1
        p = (-off) % 4
        parts.append(_pad(p) + struct.pack('<II', size, stride))
        off += p + 8
    p = (-off) % 4
    parts.append(_pad(p) + struct.pack('<I', data_offset))
    off += p + 4
    d_b, off = _doubles(off, data)
    return ENCAPSULATION_CDR_LE + b''.join(parts) + d_b


def clock(t_ns: int) -> bytes:
    """CDR of a rosgraph_msgs/msg/Clock."""
    sec, nsec = split_ns(t_ns)
    return ENCAPSULATION_CDR_LE + struct.pack('<iI', sec, nsec)


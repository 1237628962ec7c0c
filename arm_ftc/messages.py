"""The graph's messages as CDR bytes <-> numpy arrays, with the checks every input gets.

The nodes publish and subscribe raw (serialized) messages: with the joint names fixed, every
message of a topic has one byte layout in which only the stamp and the numbers change, so a
codec builds that layout once (`arm_ftc.bag.cdr`, byte-identical to what DDS delivers) and
fills in the numbers per step. That skips building Python message objects and rclpy's
conversions, the largest per-message costs of the graph. Incoming bytes in another layout (a
message from outside the graph) are parsed in full and checked the same way.

A message of the wrong length, with a non-finite value or with the wrong joint names raises
`MessageError`; the node logs it and keeps its last valid input (see `arm_ftc.nodes.common`).
"""
import struct

import numpy as np

from arm_ftc.bag import cdr

_STAMP = struct.Struct("<iI")
_COUNT = struct.Struct("<I")
_BODY = 4  # the CDR encapsulation header precedes the body; alignment counts from the body


class MessageError(ValueError):
    pass


def stamp_ns(sec, nanosec):
    return sec * 1_000_000_000 + nanosec


def clock_message(ns):
    return cdr.clock(ns)


def clock_ns(data):
    return stamp_ns(*_STAMP.unpack_from(data, _BODY))


def _align(offset, size):
    return offset + (-(offset - _BODY)) % size


def _read_count(data, offset):
    offset = _align(offset, 4)
    return _COUNT.unpack_from(data, offset)[0], offset + 4


def _read_string(data, offset):
    length, offset = _read_count(data, offset)
    return bytes(data[offset:offset + length - 1]).decode("utf-8", "replace"), offset + length


def _read_doubles(data, offset):
    count, offset = _read_count(data, offset)
    if count == 0:
        return np.empty(0), offset
    offset = _align(offset, 8)
    end = offset + 8 * count
    if end > len(data):
        raise MessageError(f"truncated message: {count} doubles do not fit in {len(data)} bytes")
    return np.frombuffer(data, dtype="<f8", count=count, offset=offset), end


def _double_offsets(data, offset, sequences):
    """Byte offsets of the data of `sequences` consecutive float64 sequences starting at offset."""
    offsets = []
    for _ in range(sequences):
        values, end = _read_doubles(data, offset)
        offsets.append(end - 8 * len(values))
        offset = end
    return offsets


class JointStateCodec:
    """JointState bytes for one arm's joint names: `encode` fills a template, `decode` checks."""

    def __init__(self, joint_names):
        self.joint_names = list(joint_names)
        self.n = len(self.joint_names)
        zeros = np.zeros(self.n)
        self._with_effort = bytearray(cdr.joint_state(0, self.joint_names, zeros, zeros, zeros))
        self._without_effort = bytearray(cdr.joint_state(0, self.joint_names, zeros, zeros))
        names_end = self._names_end(self._with_effort)
        self._offsets = _double_offsets(self._with_effort, names_end, 3)
        self._prefix = bytes(self._with_effort[_BODY + 8:names_end])  # frame_id and names

    @staticmethod
    def _names_end(data):
        offset = _BODY + 8
        _, offset = _read_string(data, offset)  # frame_id
        count, offset = _read_count(data, offset)
        for _ in range(count):
            _, offset = _read_string(data, offset)
        return offset

    def encode(self, ns, position, velocity, effort=None):
        template = self._with_effort if effort is not None else self._without_effort
        buffer = bytearray(template)
        _STAMP.pack_into(buffer, _BODY, *divmod(ns, 1_000_000_000))
        p, v, e = self._offsets
        width = 8 * self.n
        buffer[p:p + width] = np.ascontiguousarray(position, dtype="<f8").tobytes()
        buffer[v:v + width] = np.ascontiguousarray(velocity, dtype="<f8").tobytes()
        if effort is not None:
            buffer[e:e + width] = np.ascontiguousarray(effort, dtype="<f8").tobytes()
        return bytes(buffer)

    def decode(self, data, topic):
        """(stamp_ns, position, velocity, effort or None), checked."""
        try:
            stamp = stamp_ns(*_STAMP.unpack_from(data, _BODY))
            if len(data) == len(self._with_effort) and data[_BODY + 8:_BODY + 8 + len(self._prefix)] == self._prefix:
                p, v, e = self._offsets
                position = np.frombuffer(data, "<f8", self.n, p)
                velocity = np.frombuffer(data, "<f8", self.n, v)
                effort = np.frombuffer(data, "<f8", self.n, e)
            else:
                offset = _BODY + 8
                _, offset = _read_string(data, offset)
                count, offset = _read_count(data, offset)
                names = []
                for _ in range(count):
                    name, offset = _read_string(data, offset)
                    names.append(name)
                if names != self.joint_names:
                    raise MessageError(f"{topic}: joint names {names} do not match {self.joint_names}")
                position, offset = _read_doubles(data, offset)
                velocity, offset = _read_doubles(data, offset)
                effort, offset = _read_doubles(data, offset)
        except (struct.error, ValueError) as error:
            if isinstance(error, MessageError):
                raise
            raise MessageError(f"{topic}: malformed JointState ({error})") from None
        for field, values in (("position", position), ("velocity", velocity)):
            if len(values) != self.n:
                raise MessageError(f"{topic}: {field} has {len(values)} values, expected {self.n}")
            if not np.all(np.isfinite(values)):
                raise MessageError(f"{topic}: {field} holds a non-finite value {values.tolist()}")
        return stamp, position.copy(), velocity.copy(), (effort.copy() if len(effort) == self.n else None)


class ArrayCodec:
    """Float64MultiArray with a labelled row-major layout: rows named by `row_labels`, columns by
    `column_labels` (joint or parameter names). A single row is a one-dimensional layout."""

    def __init__(self, row_labels, column_labels):
        self.rows = list(row_labels)
        self.columns = list(column_labels)
        self.size = len(self.rows) * len(self.columns)
        cols = len(self.columns)
        dims = []
        if len(self.rows) > 1:
            dims.append((",".join(self.rows), len(self.rows), self.size))
        dims.append((",".join(self.columns), cols, cols))
        self._template = cdr.float64_multi_array(np.zeros(self.size), dims)
        self._data_offset = len(self._template) - 8 * self.size
        self._head = self._template[:self._data_offset]

    def encode(self, *rows):
        values = np.concatenate(rows) if len(rows) > 1 else rows[0]
        return self._head + np.ascontiguousarray(values, dtype="<f8").tobytes()

    def decode(self, data, topic):
        if len(data) == len(self._template) and data[:self._data_offset] == self._head:
            values = np.frombuffer(data, "<f8", self.size, self._data_offset)
        else:
            values = self._parse(data, topic)
        if len(values) != self.size:
            raise MessageError(f"{topic}: {len(values)} values, expected {self.size} "
                               f"({' then '.join(self.rows)} for {', '.join(self.columns)})")
        if not np.all(np.isfinite(values)):
            raise MessageError(f"{topic}: non-finite value in {values.tolist()}")
        return values.reshape(len(self.rows), len(self.columns)) if len(self.rows) > 1 else values.copy()

    @staticmethod
    def _parse(data, topic):
        """The data of any Float64MultiArray, whatever its layout."""
        try:
            count, offset = _read_count(data, _BODY)
            for _ in range(count):
                _, offset = _read_string(data, offset)
                offset = _align(offset, 4) + 8  # size and stride
            offset = _align(offset, 4) + 4      # data_offset
            values, _ = _read_doubles(data, offset)
            return values
        except (struct.error, ValueError) as error:
            if isinstance(error, MessageError):
                raise
            raise MessageError(f"{topic}: malformed Float64MultiArray ({error})") from None


def codecs(model):
    """The codec of every array topic for `model`, by topic."""
    from arm_ftc import topics
    joints = model.joint_names
    return {
        topics.FILTER_INPUT: ArrayCodec(["alpha1"], joints),
        topics.FILTER_OUTPUT: ArrayCodec(["x2c", "x2c_dot"], joints),
        topics.EFFORT_COMMANDS: ArrayCodec(["tau"], joints),
        topics.PARAMETER_ESTIMATES: ArrayCodec(["theta_hat"], model.parameter_names),
        topics.CONTROLLER_STATE: ArrayCodec(["x1_tilde", "v1", "v2", "xi1"], joints),
    }

"""
The graph's messages as CDR bytes <-> numpy arrays, with the checks every input gets.

The nodes publish and subscribe raw (serialized) messages: with the joint names fixed, every
message of a topic has one byte layout in which only the stamp and the numbers change, so a
codec builds that layout once (`joint_state_bytes`, `float64_multi_array_bytes`: the bytes DDS
delivers, zero padding and no trailing bytes) and fills in the numbers per step. That skips
building Python message objects and rclpy's conversions, the largest per-message costs of the
graph. Incoming bytes in another layout (a message from outside the graph) are parsed in full
and checked the same way. `decode_arrays` decodes a recorded topic, all its messages together.

A message of the wrong length, with a non-finite value or with the wrong joint names raises
`MessageError`; the node logs it and keeps its last valid input (see `arm_ftc.nodes.common`).

Every message of a lockstep graph carries the stamp of its step, t_k = k h, so that a node and
the recorder match it to its step (`arm_ftc.nodes.stamps`): /clock its time, JointState its
header stamp, and a Float64MultiArray, which has no header, in its layout's padding: data_offset
is 1 and data[0] is t_k in seconds (exactly k h / 1e9; a whole number of nanoseconds), before
the data its dimensions describe. A reader that honours data_offset, as the message definition
asks, reads the same values as from an unstamped array. Free-running (lockstep: false) arrays
carry no stamp, so that a ros2_control forward command controller reads them as they are.
"""
import dataclasses
from functools import partial
from math import isfinite
from operator import itemgetter
import struct
from typing import Any, NamedTuple

import numpy as np

_STAMP = struct.Struct('<iI')
_COUNT = struct.Struct('<I')
_FLOAT = struct.Struct('<d')
_BODY = 4  # the CDR encapsulation header precedes the body; alignment counts from the body
_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian


class MessageError(ValueError):
    pass


def stamp_ns(sec, nanosec):
    return sec * 1_000_000_000 + nanosec


_CLOCK = struct.Struct('<4siI')


def clock_message(ns):
    sec, nsec = divmod(ns, 1_000_000_000)
    return _CLOCK.pack(_ENCAPSULATION, sec, nsec)


def _pad(out, size):
    """Append the zero bytes that align `out` to `size`, counted from the CDR body."""
    out += bytes(-(len(out) - _BODY) % size)


def _put_count(out, count):
    _pad(out, 4)
    out += _COUNT.pack(count)


def _put_string(out, text):
    data = text.encode('utf-8')
    _put_count(out, len(data) + 1)
    out += data + b'\x00'


def _put_doubles(out, values):
    values = np.asarray(values, dtype='<f8').ravel()
    _put_count(out, values.size)
    if values.size:
        _pad(out, 8)
        out += values.tobytes()


def joint_state_bytes(stamp_ns, names, position=(), velocity=(), effort=(), frame_id=''):
    """Return the CDR of a sensor_msgs/msg/JointState, as DDS delivers it."""
    out = bytearray(clock_message(stamp_ns))
    _put_string(out, frame_id)
    _put_count(out, len(names))
    for name in names:
        _put_string(out, name)
    for values in (position, velocity, effort):
        _put_doubles(out, values)
    return bytes(out)


def float64_multi_array_bytes(data, dims=(), data_offset=0):
    """Return the CDR of a std_msgs/msg/Float64MultiArray; `dims`: (label, size, stride)."""
    dims = list(dims)
    out = bytearray(_ENCAPSULATION)
    _put_count(out, len(dims))
    for label, size, stride in dims:
        _put_string(out, label)
        _put_count(out, size)
        out += _COUNT.pack(stride)
    _put_count(out, data_offset)
    _put_doubles(out, data)
    return bytes(out)


def clock_ns(data):
    return stamp_ns(*_STAMP.unpack_from(data, _BODY))


CLOCK_LENGTH = _BODY + _STAMP.size


def decode_clock(data, topic):
    """Return the time of a rosgraph_msgs/Clock, in nanoseconds, checked."""
    if len(data) != CLOCK_LENGTH:
        raise MessageError(f'{topic}: malformed Clock ({len(data)} bytes, expected '
                           f'{CLOCK_LENGTH})')
    sec, nsec = _STAMP.unpack_from(data, _BODY)
    return sec * 1_000_000_000 + nsec


def format_stamp(ns):
    """Return a stamp in seconds as a message shows it: '0.049', '12', exact to the ns."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return f'{sec}.{nsec:09d}'.rstrip('0').rstrip('.')


def _array_stamp(seconds, topic):
    """Return the stamp an array carries in data[0], in nanoseconds; it must be exact."""
    ns = round(seconds * 1e9) if isfinite(seconds) else None
    if ns is None or ns < 0 or ns / 1e9 != seconds:
        raise MessageError(f'{topic}: stamp {seconds!r} (data[0]) is not a time of the graph, '
                           'a whole number of nanoseconds')
    return ns


def _align(offset, size):
    return offset + (-(offset - _BODY)) % size


def _read_count(data, offset):
    offset = _align(offset, 4)
    return _COUNT.unpack_from(data, offset)[0], offset + 4


def _read_string(data, offset):
    length, offset = _read_count(data, offset)
    return bytes(data[offset:offset + length - 1]).decode('utf-8', 'replace'), offset + length


def _read_doubles(data, offset):
    count, offset = _read_count(data, offset)
    if count == 0:
        return np.empty(0), offset
    offset = _align(offset, 8)
    end = offset + 8 * count
    if end > len(data):
        # Not yet a MessageError: the decoder that called it names the topic and the type.
        raise ValueError(f'truncated: {count} doubles do not fit in {len(data)} bytes')
    return np.frombuffer(data, dtype='<f8', count=count, offset=offset), end


def _read_names(data):
    """Return the names of a JointState (after stamp and frame_id) and the offset past them."""
    _, offset = _read_string(data, _BODY + 8)  # frame_id
    count, offset = _read_count(data, offset)
    names = []
    for _ in range(count):
        name, offset = _read_string(data, offset)
        names.append(name)
    return names, offset


def _double_offsets(data, offset, sequences):
    """Return where the data of `sequences` consecutive float64 sequences from `offset` start."""
    offsets = []
    for _ in range(sequences):
        values, end = _read_doubles(data, offset)
        offsets.append(end - 8 * len(values))
        offset = end
    return offsets


class _Layout(NamedTuple):
    with_effort: bool
    head: bytes           # the encapsulation header, as the graph writes it (not checked on input)
    # the message: fixed segments ("Ns"), the stamp ("iI"), the numbers ("nd")
    whole: struct.Struct
    fixed: tuple          # the fixed segments but the encapsulation header, as in a message
    fixed_of: object      # values of `whole` -> the fixed segments but the first
    numbers_of: tuple     # values of `whole` -> position, velocity (, effort), one getter each
    positions_of: object  # a message -> the position of every state name


class JointStateCodec:
    """
    JointState bytes for one arm's joint names: `encode` fills a template, `decode` checks.

    `state_names` are the names the message carries: the controlled `joint_names` first, then
    (a URDF arm's locked and mimic joints, `joint_states_codec`) the others, so that a viewer
    poses the whole arm. `decode` returns the controlled joints' values only; a message in
    another layout may name the joints in any order, with others among them (as ros2_control's
    joint_state_broadcaster sends them): those are ignored.

    A template is the message cut at its stamp and numbers: fixed segments (the encapsulation
    header, frame_id and names, the sequence lengths and their padding) around the stamp and the
    n doubles of position, velocity and effort. Encoding packs the segments and the numbers;
    decoding takes the fast path when the segments of a message equal a template's (either
    layout: with effort, or with an empty effort as the reference sends), which also proves its
    names and sequence lengths; anything else is parsed in full.
    """

    def __init__(self, joint_names, state_names=None):
        self.joint_names = list(joint_names)
        self.names = list(state_names or joint_names)
        self.n = len(self.joint_names)
        if self.names[:self.n] != self.joint_names:
            raise ValueError('state_names must start with joint_names')
        self.width = len(self.names)
        self._width = 8 * self.width
        zeros = np.zeros(self.width)
        self._layouts = {}  # by message length
        for sequences in (3, 2):
            template = joint_state_bytes(0, self.names, *[zeros] * sequences)
            _, names_end = _read_names(template)
            numbers = [slice(start, start + self._width)
                       for start in _double_offsets(template, names_end, sequences)]
            cuts = [slice(_BODY, _BODY + 8)] + numbers  # the stamp, then each sequence's doubles
            bounds = [0] + [x for cut in cuts for x in (cut.start, cut.stop)] + [len(template)]
            segments = [template[a:b] for a, b in zip(bounds[::2], bounds[1::2])]
            # One struct for the whole message, so that a single C call packs or unpacks it: for
            # arm-sized n, struct and Python floats cost a fraction of numpy's per-call overhead
            # on tiny arrays.
            fields, at, segment_at, number_at = '<', 0, [], []  # `at`: index in the unpacked tuple
            for i, segment in enumerate(segments):
                fields += f'{len(segment)}s'
                segment_at.append(at)
                at += 1
                if i == 0:  # the stamp follows the encapsulation header
                    fields += 'iI'
                    at += 2
                elif i < len(cuts):  # then each sequence's doubles follow its fixed segment
                    fields += f'{self.width}d'
                    number_at.append(at)
                    at += self.width
            whole = struct.Struct(fields)
            assert whole.size == len(template)
            self._layouts[len(template)] = _Layout(
                sequences == 3, segments[0], whole, tuple(segments[1:]),
                itemgetter(*segment_at[1:]),
                tuple(itemgetter(slice(at, at + self.n)) for at in number_at),
                partial(struct.Struct(f'<{self.width}d').unpack_from, offset=numbers[0].start))
        self._by_effort = {layout.with_effort: layout for layout in self._layouts.values()}
        # encode's packs and segments, bound once
        plain, full = self._by_effort[False], self._by_effort[True]
        self._pack_plain, self._plain = plain.whole.pack, (plain.head, *plain.fixed)
        self._pack_full, self._full = full.whole.pack, (full.head, *full.fixed)

    def encode(self, ns, position, velocity, effort=None):
        """
        Return the message at stamp `ns` of position, velocity (and effort), width values each.

        One pack of arrays' tolist(): the fixed segments between the sequences make a sequence
        of the wrong width a struct.error (a number where bytes go, or bytes where a number
        goes), which the checked conversion below then names.
        """
        sec, nsec = divmod(ns, 1_000_000_000)
        try:
            if effort is None:
                head, f0, f1, f2 = self._plain
                return self._pack_plain(head, sec, nsec, f0, *position.tolist(), f1,
                                        *velocity.tolist(), f2)
            head, f0, f1, f2, f3 = self._full
            return self._pack_full(head, sec, nsec, f0, *position.tolist(), f1,
                                   *velocity.tolist(), f2, *effort.tolist(), f3)
        except (AttributeError, TypeError, struct.error):  # not arrays, or the wrong widths
            pass
        layout = self._by_effort[effort is not None]
        fixed = layout.fixed
        values = [layout.head, sec, nsec, fixed[0], *self._floats(position),
                  fixed[1], *self._floats(velocity), fixed[2]]
        if effort is not None:
            values += [*self._floats(effort), fixed[3]]
        return layout.whole.pack(*values)

    def _floats(self, values):
        values = np.asarray(values, dtype=float).ravel().tolist()
        if len(values) != self.width:
            raise ValueError(f'{len(values)} values for {self.width} joints')
        return values

    def positions(self, data):
        """Return the position of every state name in a message of the codec's own layout."""
        return self._layouts[len(data)].positions_of(data)

    def decode(self, data, topic, want_effort=True):
        """
        Return (stamp_ns, position, velocity, effort or None), checked.

        want_effort=False: the caller reads no effort, which is then None (not converted).
        """
        try:
            layout = self._layouts.get(len(data))
            if layout is not None:
                values = layout.whole.unpack(data)
                # Equal fixed segments prove the names and the sequence lengths.
                if layout.fixed_of(values) == layout.fixed:
                    stamp = values[1] * 1_000_000_000 + values[2]
                    numbers = layout.numbers_of
                    position, velocity = numbers[0](values), numbers[1](values)
                    if not isfinite(sum(position) + sum(velocity)):  # a sum overflows too
                        self._check_finite(topic, np.array(position), np.array(velocity))
                    effort = (np.array(numbers[2](values))
                              if want_effort and layout.with_effort else None)
                    return stamp, np.array(position), np.array(velocity), effort
            stamp = stamp_ns(*_STAMP.unpack_from(data, _BODY))
            names, offset = _read_names(data)
            if not set(self.joint_names) <= set(names) or len(set(names)) != len(names):
                raise MessageError(f'{topic}: joint names {names} do not match {self.joint_names}')
            position, offset = _read_doubles(data, offset)
            velocity, offset = _read_doubles(data, offset)
            effort, offset = _read_doubles(data, offset)
            if names != self.joint_names:
                pick = [names.index(name) for name in self.joint_names]
                position, velocity, effort = (values[pick] if len(values) == len(names) else
                                              values for values in (position, velocity, effort))
        except (struct.error, ValueError) as error:
            if isinstance(error, MessageError):
                raise
            raise MessageError(f'{topic}: malformed JointState ({error})') from None
        for field, values in (('position', position), ('velocity', velocity)):
            if len(values) != self.n:
                raise MessageError(f'{topic}: {field} has {len(values)} values, expected {self.n}')
        self._check_finite(topic, position, velocity)
        return (stamp, position.copy(), velocity.copy(),
                effort.copy() if len(effort) == self.n and want_effort else None)

    def stamp_of(self, data, with_effort):
        """
        Return the stamp of a message in this codec's layout, or None for any other layout.

        The recorder files a message under a step only in the graph's own layout (its joint
        names and sequence lengths; with or without effort): every sample of a topic in a bag
        then has one layout. The numbers are not checked; the bag holds them as they came.
        """
        layout = self._layouts.get(len(data))
        if layout is None or layout.with_effort != with_effort:
            return None
        values = layout.whole.unpack(data)
        if layout.fixed_of(values) != layout.fixed:
            return None
        return stamp_ns(values[1], values[2])

    @staticmethod
    def _check_finite(topic, position, velocity):
        for field, values in (('position', position), ('velocity', velocity)):
            if not np.isfinite(values).all():
                raise MessageError(f'{topic}: {field} holds a non-finite value {values.tolist()}')


class TransformCodec:
    """
    tf2_msgs/msg/TFMessage bytes for fixed (parent, child) frame pairs: `encode` fills them in.

    Each TransformStamped is the header (stamp, frame_id = parent), child_frame_id, then the
    translation and rotation (x y z, qx qy qz qw): the message is its fixed segments joined with
    the stamp and each pair's 56 bytes of numbers, taken from the values' bytes as they are.
    """

    def __init__(self, frames):
        self.frames = [tuple(pair) for pair in frames]
        out = bytearray(_ENCAPSULATION)
        _put_count(out, len(self.frames))
        holes = []
        for parent, child in self.frames:
            _pad(out, 4)
            holes.append((len(out), 8))  # the stamp
            out += bytes(8)
            _put_string(out, parent)
            _put_string(out, child)
            _pad(out, 8)
            holes.append((len(out), 56))  # the numbers
            out += bytes(56)
        at, segments = 0, []
        for offset, size in holes:
            segments.append(bytes(out[at:offset]))
            at = offset + size
        self._pairs = [(segments[2 * k], segments[2 * k + 1], slice(56 * k, 56 * k + 56))
                       for k in range(len(self.frames))]
        self._last = bytes(out[at:])

    def encode(self, ns, values):
        """Return the message at stamp `ns` of the (m, 7) `values`, one row per frame pair."""
        stamp = _STAMP.pack(*divmod(ns, 1_000_000_000))
        numbers = np.asarray(values, dtype='<f8')
        if numbers.shape != (len(self.frames), 7):
            raise ValueError(f'{numbers.shape} transform values for {len(self.frames)} frame '
                             'pairs of 7 (x y z qx qy qz qw)')
        numbers = memoryview(numbers.tobytes())
        parts = []
        for head, middle, cut in self._pairs:
            parts += (head, stamp, middle, numbers[cut])
        parts.append(self._last)
        return b''.join(parts)


class TfMessages:
    """
    The /tf message of each joint_states message of a URDF arm: its movable joints' transforms.

    Called with a joint_states message (bytes) and a stamp, it returns the TFMessage of
    `frames`, (parent, child) per movable joint, at the message's positions through
    `transforms` (core.transforms.JointTransforms), or None for a message in none of the
    codec's own layouts. It pickles as its plain arguments, so that the recorder's bag writer
    process makes /tf there (bag.writer.BagWriter.derive) with the same code.
    """

    def __init__(self, joint_names, state_names, frames, transforms):
        self._arguments = (list(joint_names), list(state_names),
                           [tuple(pair) for pair in frames], transforms)
        self._positions = JointStateCodec(joint_names, state_names).positions
        self._codec = TransformCodec(frames)
        self._transforms = transforms

    def __reduce__(self):
        return type(self), self._arguments

    def __call__(self, data, time_ns):
        try:
            positions = self._positions(data)
        except KeyError:
            return None
        return self._codec.encode(time_ns, self._transforms(positions))


class ArrayCodec:
    """
    Float64MultiArray with a labelled row-major layout, stamped or not.

    Rows are named by `row_labels`, columns by `column_labels` (joint or parameter names). A
    single row is a one-dimensional layout. A `stamped` codec puts the step's stamp in data[0]
    with data_offset 1 (see the module's docstring); `encode` then takes it as `stamp_ns`.
    """

    def __init__(self, row_labels, column_labels, stamped=False):
        self.rows = list(row_labels)
        self.columns = list(column_labels)
        self.stamped = stamped
        self.size = len(self.rows) * len(self.columns)
        cols = len(self.columns)
        dims = []
        if len(self.rows) > 1:
            dims.append((','.join(self.rows), len(self.rows), self.size))
        dims.append((','.join(self.columns), cols, cols))
        offset = 1 if stamped else 0
        self._template = float64_multi_array_bytes(np.zeros(self.size + offset), dims,
                                                   data_offset=offset)
        self._data_offset = len(self._template) - 8 * (self.size + offset)
        self._head = self._template[:self._data_offset]
        self._length = len(self._template)
        # The whole message, its fixed head and then the numbers, decoded to Python floats: see
        # JointStateCodec
        self._whole = struct.Struct(f'<{self._data_offset}s{self.size + offset}d')
        self._shape = (len(self.rows), len(self.columns)) if len(self.rows) > 1 else None

    def encode(self, *rows, stamp_ns=None):
        """
        Return the message of `rows` (then `stamp_ns`, stamped): one pack of arrays' tolist().

        Rows of another kind (lists, a 2-D array) or of the wrong count of values make a
        struct.error or a TypeError first, and are then converted and checked.
        """
        values = [self._head, stamp_ns / 1e9] if self.stamped else [self._head]
        try:
            for row in rows:
                values += row.tolist()
            return self._whole.pack(*values)
        except (AttributeError, TypeError, struct.error):
            pass
        values = values[:1 + self.stamped] + np.concatenate(
            [np.ravel(np.asarray(row, dtype=float)) for row in rows]).tolist()
        if len(values) != self.size + self.stamped + 1:
            raise ValueError(f'{len(values) - self.stamped - 1} values for '
                             f"{' then '.join(self.rows)} of {', '.join(self.columns)} "
                             f'({self.size} expected)')
        return self._whole.pack(*values)

    def decode(self, data, topic):
        """Return the values of a message, checked (see decode_with_stamp)."""
        return self.decode_with_stamp(data, topic)[1]

    def decode_with_stamp(self, data, topic):
        """
        Return (stamp in ns or None, values) of a message, checked.

        A stamped codec requires the stamp; an unstamped one skips the padding data_offset
        names, so it reads a stamped array's values too.
        """
        stamp = None
        values = self._whole.unpack(data) if len(data) == self._length else None
        if values is not None and values[0] == self._head:
            if self.stamped:
                seconds, values = values[1], values[2:]
                try:
                    stamp = round(seconds * 1e9)
                except (ValueError, OverflowError):  # not finite
                    stamp = -1
                if stamp < 0 or stamp / 1e9 != seconds:
                    _array_stamp(seconds, topic)  # raises, with the reason
            else:
                values = values[1:]
            # a sum of finite values overflows only near the largest double: then looked at
            finite = isfinite(sum(values)) or all(map(isfinite, values))
            values = np.array(values)
            if finite:
                return stamp, values if self._shape is None else values.reshape(self._shape)
        else:
            offset, values = self._parse(data, topic)
            if self.stamped:
                if offset != 1 or not len(values):
                    raise MessageError(
                        f'{topic}: {values[offset:].tolist()} without the step stamp of the '
                        f"graph's arrays (data_offset {offset}, expected 1: data[0] is t_k)")
                stamp = values[0]
            values = values[offset:].copy()
            if len(values) != self.size:
                raise MessageError(f'{topic}: {len(values)} values, expected {self.size} '
                                   f"({' then '.join(self.rows)} for {', '.join(self.columns)})")
            finite = np.isfinite(values).all()
            if stamp is not None:
                stamp = _array_stamp(float(stamp), topic)
        if not finite:
            raise MessageError(f'{topic}: non-finite value in {values.tolist()}')
        values = (values.reshape(len(self.rows), len(self.columns)) if len(self.rows) > 1
                  else values)
        return stamp, values

    def stamp_of(self, data):
        """
        Return the stamp of a message in this codec's layout, or None for any other layout.

        An unstamped codec returns 0 for its layout. As JointStateCodec.stamp_of, for the
        recorder: the numbers are not checked.
        """
        if len(data) != self._length or data[:self._data_offset] != self._head:
            return None
        if not self.stamped:
            return 0
        try:
            return _array_stamp(_FLOAT.unpack_from(data, self._data_offset)[0], '')
        except MessageError:
            return None

    @staticmethod
    def _parse(data, topic):
        """Return data_offset and the data of any Float64MultiArray, whatever its layout."""
        try:
            count, offset = _read_count(data, _BODY)
            for _ in range(count):
                _, offset = _read_string(data, offset)
                offset = _align(offset, 4) + 8  # size and stride
            offset = _align(offset, 4)
            data_offset = _COUNT.unpack_from(data, offset)[0]
            values, _ = _read_doubles(data, offset + 4)
        except (struct.error, ValueError) as error:
            if isinstance(error, MessageError):
                raise
            raise MessageError(f'{topic}: malformed Float64MultiArray ({error})') from None
        if data_offset > len(values):
            raise MessageError(f'{topic}: data_offset {data_offset} past the {len(values)} '
                               'values of the message')
        return data_offset, values


def state_names(model):
    """Return the names joint_states carries for `model`: its joints, then a URDF's others."""
    return tuple(getattr(model, 'state_names', model.joint_names))


def joint_states_codec(model):
    """Return the codec of joint_states for `model` (every movable joint of a URDF arm)."""
    return JointStateCodec(model.joint_names, state_names(model))


def tf_messages(model):
    """Return the TfMessages of `model`'s movable joints, or None for a model without /tf."""
    if not getattr(model, 'tf_moving', None):
        return None
    return TfMessages(model.joint_names, state_names(model), model.tf_moving, model.transforms)


def codecs(model, stamped=False):
    """Return the codec of every array topic for `model`, by topic; `stamped` in lockstep."""
    from arm_ftc import topics
    joints = model.joint_names
    return {
        topics.FILTER_INPUT: ArrayCodec(['alpha1'], joints, stamped),
        topics.FILTER_OUTPUT: ArrayCodec(['x2c', 'x2c_dot'], joints, stamped),
        topics.FILTER_STATE: ArrayCodec(['phi1', 'phi2'], joints, stamped),
        topics.EFFORT_COMMANDS: ArrayCodec(['tau'], joints, stamped),
        topics.PARAMETER_ESTIMATES: ArrayCodec(['theta_hat'], model.parameter_names, stamped),
        topics.CONTROLLER_STATE: ArrayCodec(['x1_tilde', 'v1', 'v2', 'xi1'], joints, stamped),
    }


JOINT_STATE = 'sensor_msgs/msg/JointState'
MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
CLOCK = 'rosgraph_msgs/msg/Clock'


@dataclasses.dataclass
class TopicArrays:
    """
    A recorded topic as arrays, one row per message, in log-time order.

    `arrays`: position, velocity, effort (JointState), data (Float64MultiArray), none (Clock).
    `stamp_ns`: the header stamp or the clock, None for Float64MultiArray. `names`: the joint
    names or dimension labels. `info`: frame_id, or dims and data_offset.
    """

    topic: str
    type_name: str
    log_time_ns: Any
    stamp_ns: Any
    arrays: dict = dataclasses.field(default_factory=dict)
    names: list = dataclasses.field(default_factory=list)
    info: dict = dataclasses.field(default_factory=dict)

    def __getitem__(self, key):
        return self.arrays[key]

    def __len__(self):
        return len(self.log_time_ns)


def _layout(type_name, data):
    """Return (what a topic's messages share, info, [(field, offset of its doubles, count)])."""
    offset, fields = _BODY + 8, []
    if type_name == JOINT_STATE:
        info = {'frame_id': _read_string(data, offset)[0]}
        key, offset = _read_names(data)
        sequences = ('position', 'velocity', 'effort')
    elif type_name == MULTI_ARRAY:
        count, offset = _read_count(data, _BODY)
        key = []
        for _ in range(count):
            label, offset = _read_string(data, offset)
            size, offset = _read_count(data, offset)
            stride, offset = _read_count(data, offset)
            key.append((label, size, stride))
        data_offset, offset = _read_count(data, offset)
        info, sequences = {'dims': key, 'data_offset': data_offset}, ('data',)
    elif type_name == CLOCK:
        key, info, sequences = [], {}, ()
    else:
        raise MessageError(f'no arrays of {type_name}: of {JOINT_STATE}, {MULTI_ARRAY} or {CLOCK}')
    for name in sequences:
        values, offset = _read_doubles(data, offset)
        fields.append((name, offset - 8 * len(values), len(values)))
    if offset != len(data):
        raise ValueError(f'{len(data) - offset} bytes past the message')
    return (key, [size for *_, size in fields]), info, fields


def decode_arrays(topic, type_name, log_times, payloads):
    """Return the CDR `payloads` of one topic as TopicArrays; all must have one layout."""
    log_times = np.array(log_times, np.int64)
    if not payloads:
        return TopicArrays(topic, type_name, log_times, None if type_name == MULTI_ARRAY else
                           log_times)
    try:
        (key, _), info, fields = _layout(type_name, payloads[0])
        rows = np.frombuffer(b''.join(payloads), np.uint8).reshape(len(payloads), -1)
        fixed = np.ones(rows.shape[1], bool)
        fixed[_BODY:_BODY + 8] = type_name == MULTI_ARRAY  # elsewhere the stamp
        for _, start, size in fields:
            fixed[start:start + 8 * size] = False
        if not (rows[:, fixed] == rows[:1, fixed]).all():
            raise ValueError('the bytes around their numbers differ')
    except (ValueError, struct.error, UnicodeDecodeError) as error:
        raise MessageError(f'{topic}: its messages are not all of one layout, as the graph '
                           f'publishes them ({error})') from None
    order = np.argsort(log_times, kind='stable')
    stamp = None
    if type_name != MULTI_ARRAY:
        sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
        stamp = (sec * 1_000_000_000 + np.ascontiguousarray(rows[:, 8:12]).view('<u4')[:, 0])
    arrays = {name: np.ascontiguousarray(rows[:, start:start + 8 * size]).view('<f8')[order]
              for name, start, size in fields}
    names = [dim[0] for dim in key] if type_name == MULTI_ARRAY else list(key)
    return TopicArrays(topic, type_name, log_times[order], None if stamp is None else
                       stamp[order], arrays, names, info)

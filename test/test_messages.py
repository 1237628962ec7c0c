"""The graph's CDR codecs: the fast paths agree with the generic encoder and reject bad input."""
from arm_ftc import messages
from arm_ftc.messages import (
    ArrayCodec,
    clock_message,
    float64_multi_array_bytes,
    joint_state_bytes,
    JointStateCodec,
    MessageError,
)
import numpy as np
import pytest

JOINTS = ['joint_2', 'joint_3']


@pytest.mark.parametrize('effort', [None, [5.0, -6.5]])
def test_joint_state_round_trip_matches_the_generic_encoder(effort):
    codec = JointStateCodec(JOINTS)
    ns = 12_345_678_901
    data = codec.encode(ns, np.array([1.0, 2.0]), np.array([-3.0, 4.25]),
                        None if effort is None else np.array(effort))
    generic = joint_state_bytes(ns, JOINTS, [1.0, 2.0], [-3.0, 4.25],
                                *([] if effort is None else [effort]))
    assert data == bytes(generic)
    stamp, position, velocity, decoded_effort = codec.decode(data, 'joint_states')
    assert stamp == ns
    assert position.tolist() == [1.0, 2.0] and velocity.tolist() == [-3.0, 4.25]
    assert (decoded_effort is None) if effort is None else decoded_effort.tolist() == effort
    position[0] = 9.0  # decoded arrays are the node's own, writable
    assert codec.decode(data, 'joint_states')[1][0] == 1.0


def test_joint_state_of_the_template_length_with_other_counts_is_parsed_in_full():
    # 3 positions and 1 velocity take the bytes of 2 + 2: the length alone must not select the fast
    # path
    codec = JointStateCodec(JOINTS)
    data = bytes(joint_state_bytes(5, JOINTS, [1.0, 2.0, 3.0], [4.0]))
    assert len(data) == len(codec.encode(5, [1.0, 2.0], [3.0, 4.0]))
    with pytest.raises(MessageError, match='position has 3 values, expected 2'):
        codec.decode(data, 'joint_states')


def test_joint_state_from_outside_the_graph_in_another_layout_is_accepted():
    codec = JointStateCodec(JOINTS)
    data = bytes(joint_state_bytes(7, JOINTS, [1.0, 2.0], [3.0, 4.0], [0.5, 0.25, 0.125]))
    _, position, velocity, effort = codec.decode(data, 'joint_states')
    assert position.tolist() == [1.0, 2.0] and velocity.tolist() == [3.0, 4.0]
    assert effort is None  # an effort of the wrong width is not passed on


@pytest.mark.parametrize('bad, match', [
    ({'names': ['joint_2', 'elbow']}, 'joint names'),
    ({'position': [1.0, float('nan')]}, 'position holds a non-finite value'),
    ({'velocity': [float('inf'), 0.0]}, 'velocity holds a non-finite value'),
    ({'velocity': [1.0]}, 'velocity has 1 values, expected 2'),
])
def test_joint_state_rejections_name_the_problem(bad, match):
    codec = JointStateCodec(JOINTS)
    fields = {'names': JOINTS, 'position': [1.0, 2.0], 'velocity': [3.0, 4.0]}
    fields.update(bad)
    data = bytes(joint_state_bytes(1, fields['names'], fields['position'], fields['velocity']))
    with pytest.raises(MessageError, match=match):
        codec.decode(data, 'joint_states')


def test_truncated_joint_state_is_a_message_error():
    codec = JointStateCodec(JOINTS)
    data = codec.encode(1, [1.0, 2.0], [3.0, 4.0], [0.0, 0.0])
    with pytest.raises(MessageError, match='joint_states'):
        codec.decode(data[:-9], 'joint_states')


def test_array_codec_rows_and_checks():
    codec = ArrayCodec(['x2c', 'x2c_dot'], JOINTS)
    data = codec.encode(np.array([1.0, 2.0]), np.array([3.0, 4.0]))
    layout = [('x2c,x2c_dot', 2, 4), (','.join(JOINTS), 2, 2)]
    assert data == bytes(float64_multi_array_bytes([1.0, 2.0, 3.0, 4.0], layout))
    assert codec.decode(data, 'command_filter/output').tolist() == [[1.0, 2.0], [3.0, 4.0]]
    with pytest.raises(MessageError, match='non-finite value'):
        codec.decode(codec.encode(np.array([1.0, np.nan]),
                     np.array([3.0, 4.0])), 'command_filter/output')
    # any layout from outside the graph is read by its data; the count must still match
    plain = bytes(float64_multi_array_bytes([1.0, 2.0, 3.0], []))
    with pytest.raises(MessageError, match='3 values, expected 4'):
        codec.decode(plain, 'command_filter/output')
    single = ArrayCodec(['tau'], JOINTS)
    assert single.decode(bytes(float64_multi_array_bytes(
        [7.0, 8.0], [])), 'tau').tolist() == [7.0, 8.0]
    with pytest.raises(Exception):
        single.encode(np.array([1.0, 2.0, 3.0]))  # a wrong width never leaves as a message
    # rows of another kind pack the same bytes as arrays; wrong widths never pass
    assert codec.encode(np.array([[1.0, 2.0], [3.0, 4.0]])) == data == codec.encode(
        [1.0, 2.0], (3, 4))
    with pytest.raises(ValueError, match='3 values for x2c then x2c_dot'):
        codec.encode(np.array([1.0, 2.0]), np.array([3.0]))
    joints = JointStateCodec(JOINTS)
    with pytest.raises(ValueError, match='3 values for 2 joints'):
        joints.encode(0, np.array([1.0, 2.0, 3.0]), np.array([3.0]))


def _same_but_padding(ours, rclpys, marked):
    """
    Tell whether our CDR is rclpy's but for its alignment padding, which we zero-fill.

    rclpy leaves the padding bytes as they were in memory and pads the end to 8 bytes; `marked`
    is our message with its padding written as 0xff (the positions to compare as zeros).
    """
    padding = [a != b for a, b in zip(ours, marked)]
    return (len(ours) == len(marked) and 0 <= len(rclpys) - len(ours) < 8
            and all(a == 0 if pad else a == b for a, b, pad in zip(ours, rclpys, padding)))


def _marked(monkeypatch, build, *args):
    """Return build(*args) with the generic encoder's padding written as 0xff."""
    with monkeypatch.context() as patch:
        patch.setattr(messages, '_pad', lambda out, size: out.extend(
            b'\xff' * (-(len(out) - messages._BODY) % size)))
        return bytes(build(*args))


@pytest.mark.parametrize('effort, state_names', [
    (None, None), ([0.25, -0.5], None), ([0.25, -0.5, float('nan')], JOINTS + ['mimic'])])
def test_joint_state_bytes_are_rclpys(effort, state_names, monkeypatch):
    """The codec writes what rclpy serialises (and deserialises back), padding zero-filled."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    codec = JointStateCodec(JOINTS, state_names)
    position, velocity = np.arange(1.0, codec.width + 1), -np.arange(codec.width) / 4
    data = codec.encode(12_345_678_901, position, velocity,
                        None if effort is None else np.array(effort))
    message = JointState(name=codec.names, position=position.tolist(),
                         velocity=velocity.tolist(), effort=effort or [])
    message.header.stamp.sec, message.header.stamp.nanosec = 12, 345_678_901
    marked = _marked(monkeypatch, joint_state_bytes, 12_345_678_901, codec.names, position,
                     velocity, effort or [])
    assert _same_but_padding(data, serialize_message(message), marked)
    back = deserialize_message(data, JointState)
    assert (back.name, back.header.stamp.sec, back.header.stamp.nanosec) == (
        codec.names, 12, 345_678_901)
    assert list(back.position) == position.tolist() and list(back.velocity) == velocity.tolist()
    np.testing.assert_array_equal(back.effort, effort or [])


@pytest.mark.parametrize('rows, stamped', [(['tau'], True), (['x2c', 'x2c_dot'], True),
                                           (['x1_tilde', 'v1', 'v2', 'xi1'], False)])
def test_array_and_clock_bytes_are_rclpys(rows, stamped, monkeypatch):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
    codec = ArrayCodec(rows, JOINTS, stamped)
    values = np.arange(len(rows) * len(JOINTS), dtype=float).reshape(len(rows), -1) - 1.5
    data = codec.encode(*values, stamp_ns=5_000_000 if stamped else None)
    dims = [(','.join(JOINTS), 2, 2)]
    if len(rows) > 1:
        dims.insert(0, (','.join(rows), len(rows), values.size))
    numbers = [0.005] * stamped + values.ravel().tolist()
    message = Float64MultiArray(data=numbers, layout=MultiArrayLayout(
        dim=[MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims],
        data_offset=int(stamped)))
    marked = _marked(monkeypatch, float64_multi_array_bytes, numbers, dims, int(stamped))
    assert _same_but_padding(data, serialize_message(message), marked)
    assert codec.decode_with_stamp(data, 't')[0] == (5_000_000 if stamped else None)
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 3, 7
    assert clock_message(3_000_000_007) == serialize_message(clock)

"""The graph's CDR codecs: the fast paths agree with the generic encoder and reject bad input."""
from arm_ftc.bag import cdr
from arm_ftc.messages import ArrayCodec, JointStateCodec, MessageError
import numpy as np
import pytest

JOINTS = ['joint_2', 'joint_3']


@pytest.mark.parametrize('effort', [None, [5.0, -6.5]])
def test_joint_state_round_trip_matches_the_generic_encoder(effort):
    codec = JointStateCodec(JOINTS)
    ns = 12_345_678_901
    data = codec.encode(ns, np.array([1.0, 2.0]), np.array([-3.0, 4.25]),
                        None if effort is None else np.array(effort))
    generic = cdr.joint_state(ns, JOINTS, [1.0, 2.0],
                              [-3.0, 4.25], *([] if effort is None else [effort]))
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
    data = bytes(cdr.joint_state(5, JOINTS, [1.0, 2.0, 3.0], [4.0]))
    assert len(data) == len(codec.encode(5, [1.0, 2.0], [3.0, 4.0]))
    with pytest.raises(MessageError, match='position has 3 values, expected 2'):
        codec.decode(data, 'joint_states')


def test_joint_state_from_outside_the_graph_in_another_layout_is_accepted():
    codec = JointStateCodec(JOINTS)
    data = bytes(cdr.joint_state(7, JOINTS, [1.0, 2.0], [3.0, 4.0], [0.5, 0.25, 0.125]))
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
    data = bytes(cdr.joint_state(1, fields['names'], fields['position'], fields['velocity']))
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
    assert data == bytes(cdr.float64_multi_array([1.0, 2.0, 3.0, 4.0], layout))
    assert codec.decode(data, 'command_filter/output').tolist() == [[1.0, 2.0], [3.0, 4.0]]
    with pytest.raises(MessageError, match='non-finite value'):
        codec.decode(codec.encode(np.array([1.0, np.nan]),
                     np.array([3.0, 4.0])), 'command_filter/output')
    # any layout from outside the graph is read by its data; the count must still match
    plain = bytes(cdr.float64_multi_array([1.0, 2.0, 3.0], []))
    with pytest.raises(MessageError, match='3 values, expected 4'):
        codec.decode(plain, 'command_filter/output')
    single = ArrayCodec(['tau'], JOINTS)
    assert single.decode(bytes(cdr.float64_multi_array(
        [7.0, 8.0], [])), 'tau').tolist() == [7.0, 8.0]
    with pytest.raises(Exception):
        single.encode(np.array([1.0, 2.0, 3.0]))  # a wrong width never leaves as a message

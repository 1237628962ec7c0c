"""arm_ftc.bag: rosbag2 (Jazzy, MCAP) writing, reading, recovery and exact CDR bytes."""
import os
from pathlib import Path
import textwrap
import time
import uuid

from arm_ftc.bag import (
    bag_metadata,
    bag_metadata_records,
    bag_topics,
    BagWriter,
    cdr,
    definitions,
    read_bag,
    read_raw,
    read_topic_arrays,
    recover,
)
from arm_ftc.bag.metadata import INT64_MAX, parse_qos_profiles
from arm_ftc.bag.recover import main as recover_main
from conftest import sigkill_writer
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk, StreamReader
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
JS, FMA, CLK = 'sensor_msgs/msg/JointState', 'std_msgs/msg/Float64MultiArray', 'rosgraph_msgs/msg/Clock'
NAMES = ['shoulder', 'elbow', 'wrist']
QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile'}


# ----------------------------------------------------------------------------- helpers

def js_msg(t_ns, q, frame_id='', names=NAMES):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = cdr.split_ns(t_ns)
    m.header.frame_id = frame_id
    m.name = list(names)
    m.position = [float(v) for v in q]
    m.velocity = [float(v) * 2 for v in q]
    m.effort = [] if len(q) == 0 else [float(v) * -3 for v in q]
    return m


def fma_msg(u):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label='u', size=len(u), stride=len(u))]
    m.data = [float(v) for v in u]
    return m


def clock_msg(t_ns):
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = cdr.split_ns(t_ns)
    return m


def scenario(n_steps=200, dt_ns=1_000_000, t0_ns=3_000_000_000):
    """Interleaved (topic, type, time, msg) like a simulation run produces them."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(n_steps):
        t = t0_ns + k * dt_ns
        out.append(('/clock', CLK, t, clock_msg(t)))
        out.append(('/joint_states', JS, t, js_msg(t, rng.standard_normal(3))))
        if k % 2 == 0:
            out.append(('/arm/command', FMA, t, fma_msg(rng.standard_normal(2))))
    return out


def write_bag(directory, msgs, *, chunk_size=4096, config=None, **kw):
    with BagWriter(directory, chunk_size=chunk_size, **kw) as bag:
        for topic, type_name in (('/clock', CLK), ('/joint_states', JS), ('/arm/command', FMA)):
            bag.add_topic(topic, type_name, [QOS])
        if config is not None:
            bag.add_metadata('arm_ftc.config', config)
        for topic, _type, t, m in msgs:
            bag.write(topic, cdr.serialize(m), t)
    return bag


@pytest.fixture(scope='module')
def sample(tmp_path_factory):
    msgs = scenario()
    d = tmp_path_factory.mktemp('bags') / 'run'
    write_bag(d, msgs, config={'config': 'controller:\n  k1: 7.0\n', 'seed': '7'})
    return d, msgs


# ------------------------------------------------------------------------- definitions

def test_definition_text_has_dependencies_in_rosbag2_form():
    text = definitions.message_definition(JS)
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    share = definitions.package_share_directory('sensor_msgs')
    assert parts[0] == (share / 'msg' / 'JointState.msg').read_text()
    assert [p.split('\n', 1)[0] for p in parts[1:]] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert 'builtin_interfaces/Time stamp' in parts[1] and 'uint32 nanosec' in parts[2]
    assert definitions.dependencies(FMA) == ['std_msgs/MultiArrayLayout',
                                             'std_msgs/MultiArrayDimension']
    assert definitions.dependencies(CLK) == ['builtin_interfaces/Time']
    assert definitions.message_definition('sensor_msgs/JointState') == text  # short name
    assert definitions.message_definition(JS) is text  # cached


# --------------------------------------------------------------- CDR vs DDS raw bytes

@pytest.fixture(scope='module')
def ros_context():
    """An isolated rclpy context: discovery OFF (in-process matching only, no network)."""
    import rclpy
    from rclpy.context import Context

    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


def test_exact_cdr_equals_raw_subscription_bytes(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    cases = [
        (JointState, js_msg(1_500_000_001, [0.1, -0.2, 0.3], frame_id='base')),
        (JointState, js_msg(7, [1.0], frame_id='', names=['a'])),
        (JointState, js_msg(2_000_000_000, [], frame_id='world_x', names=[])),
        (Float64MultiArray, fma_msg([1.0, 2.0, 3.0])),
        (Float64MultiArray, fma_msg([])),
        (Clock, clock_msg(12_345_678_901)),
    ]
    node = rclpy.create_node('bag_cdr_probe', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        received, pubs = {}, []
        for i, (cls, msg) in enumerate(cases):
            topic = f'/cdr_probe_{uuid.uuid4().hex[:8]}_{i}'
            node.create_subscription(cls, topic, lambda b, i=i: received.setdefault(i, b),
                                     10, raw=True)
            pubs.append((node.create_publisher(cls, topic, 10), msg))
        deadline = time.monotonic() + 15
        while len(received) < len(cases) and time.monotonic() < deadline:
            for i, (pub, msg) in enumerate(pubs):
                if i not in received:
                    pub.publish(msg)
            ex.spin_once(timeout_sec=0.02)
        assert len(received) == len(cases), 'raw subscriptions did not deliver'
        # rosbag2's recorder gets the type hash from the endpoint info, as definitions does
        info = node.get_publishers_info_by_topic(pubs[0][0].topic_name)
        assert str(info[0].topic_type_hash) == definitions.type_description_hash(JS)
    finally:
        ex.shutdown()
        node.destroy_node()

    for i, (cls, msg) in enumerate(cases):
        mine = cdr.serialize(msg)
        assert mine == received[i], cls.__name__          # same length, same zero padding
        assert deserialize_message(mine, cls) == msg
        assert len(serialize_message(msg)) >= len(mine)   # the wheels' buffer is >= payload
    # the fast special-case encoders agree with the generic one
    m = cases[0][1]
    assert cdr.joint_state(1_500_000_001, NAMES, m.position, m.velocity, m.effort, 'base') == \
        cdr.serialize(m)
    assert cdr.float64_multi_array([1.0, 2.0, 3.0], [('u', 3, 3)]) == cdr.serialize(cases[3][1])
    assert cdr.clock(12_345_678_901) == cdr.serialize(cases[5][1])


# ------------------------------------------------------------------- write / read back

def test_round_trip(sample):
    d, msgs = sample
    got = list(read_bag(d))
    assert len(got) == len(msgs)
    for (topic, type_name, t, m), g in zip(msgs, got):
        assert (g.topic, g.type_name, g.log_time_ns) == (topic, type_name, t)
        assert g.message == m
    raw = list(read_raw(d, topics='/joint_states'))
    assert [
    r.data for r in raw] == [
        cdr.serialize(m) for tp,
        _,
        _,
         m in msgs if tp == '/joint_states']
    assert all(r.publish_time_ns == r.log_time_ns for r in raw)
    topics = bag_topics(d)
    assert {k: v['message_count'] for k, v in topics.items()} == {
        '/clock': 200, '/joint_states': 200, '/arm/command': 100}


def test_mcap_file_is_a_valid_indexed_ros2_bag(sample):
    d, msgs = sample
    path = d / 'run_0.mcap'
    with open(path, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())  # CRC-checks every chunk
    assert n == len(msgs)
    assert header.profile == 'ros2' and header.library.startswith('arm_ftc.bag/')
    assert {s.name: s.encoding for s in summary.schemas.values()} == {
        CLK: 'ros2msg', JS: 'ros2msg', FMA: 'ros2msg'}
    for s in summary.schemas.values():
        assert s.data.decode() == definitions.message_definition(s.name)
    for ch in summary.channels.values():
        assert ch.message_encoding == 'cdr'
        assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert ch.metadata['offered_qos_profiles'].startswith('- history: keep_last\n  depth: 10')
        assert parse_qos_profiles(ch.metadata['offered_qos_profiles'])[
                                  0]['reliability'] == 'reliable'
        schema = summary.schemas[ch.schema_id]
        assert ch.metadata['topic_type_hash'] == definitions.type_description_hash(schema.name)
        assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
    st = summary.statistics
    assert st.message_count == len(msgs) and st.chunk_count == len(summary.chunk_indexes) > 3
    assert (st.message_start_time, st.message_end_time) == (msgs[0][2], msgs[-1][2])
    assert all(ci.compression == 'zstd' and ci.message_index_offsets for ci in summary.chunk_indexes)
    assert {mi.name for mi in summary.metadata_indexes} == {'rosbag2', 'arm_ftc.config'}
    # a linear read reaches the footer and the closing magic
    with open(path, 'rb') as f:
        kinds = [type(r).__name__ for r in StreamReader(f, validate_crcs=True).records]
    assert kinds[0] == 'Header' and kinds[-1] == 'Footer' and 'DataEnd' in kinds


def test_metadata_yaml_has_rosbag2_jazzy_fields(sample):
    d, msgs = sample
    info = yaml.safe_load((d / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['starting_time'] == {'nanoseconds_since_epoch': msgs[0][2]}
    assert info['duration'] == {'nanoseconds': msgs[-1][2] - msgs[0][2]}
    assert info['message_count'] == len(msgs)
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['files'] == [{'path': 'run_0.mcap', 'starting_time': info['starting_time'],
                              'duration': info['duration'], 'message_count': len(msgs)}]
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] is None and info['ros_distro'] == 'jazzy'
    tm = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {k: v['message_count'] for k, v in tm.items()} == {
        '/clock': 200, '/joint_states': 200, '/arm/command': 100}
    js = tm['/joint_states']['topic_metadata']
    assert list(js) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                        'type_description_hash']
    assert js['type'] == JS and js['serialization_format'] == 'cdr'
    assert js['type_description_hash'] == definitions.type_description_hash(JS)
    assert js['offered_qos_profiles'] == [{
        'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
        'deadline': {'sec': 0, 'nsec': 0}, 'lifespan': {'sec': 0, 'nsec': 0},
        'liveliness': 'system_default', 'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False}]
    # the MCAP "rosbag2" record: first written at open (empty), finally equal to metadata.yaml
    records = [r for name, r in bag_metadata_records(d) if name == 'rosbag2']
    assert len(records) == 2
    opening = yaml.safe_load(records[0]['serialized_metadata'])
    assert opening['message_count'] == 0 and opening['topics_with_message_count'] == []
    assert opening['starting_time']['nanoseconds_since_epoch'] == INT64_MAX
    assert yaml.safe_load(bag_metadata(d)['rosbag2']['serialized_metadata']) == info
    assert bag_metadata(d)['arm_ftc.config'] == {'config': 'controller:\n  k1: 7.0\n', 'seed': '7'}


def test_metadata_yaml_text_is_what_rosbag2_writes(tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    with BagWriter(tmp_path / 'tiny') as bag:
        bag.add_topic(
    '/clock',
    CLK,
    QoSProfile(
        depth=1,
         reliability=ReliabilityPolicy.BEST_EFFORT))
        bag.write('/clock', cdr.clock(5), 5)
        bag.write('/clock', cdr.clock(15), 15)
    h = definitions.type_description_hash(CLK)
    assert (tmp_path / 'tiny' / 'metadata.yaml').read_text() == textwrap.dedent(f"""\
        rosbag2_bagfile_information:
          version: 9
          storage_identifier: mcap
          duration:
            nanoseconds: 10
          starting_time:
            nanoseconds_since_epoch: 5
          message_count: 2
          topics_with_message_count:
            - topic_metadata:
                name: /clock
                type: rosgraph_msgs/msg/Clock
                serialization_format: cdr
                offered_qos_profiles:
                  - history: keep_last
                    depth: 1
                    reliability: best_effort
                    durability: volatile
                    deadline:
                      sec: 0
                      nsec: 0
                    lifespan:
                      sec: 0
                      nsec: 0
                    liveliness: system_default
                    liveliness_lease_duration:
                      sec: 0
                      nsec: 0
                    avoid_ros_namespace_conventions: false
                type_description_hash: {h}
              message_count: 2
          compression_format: ""
          compression_mode: ""
          relative_file_paths:
            - tiny_0.mcap
          files:
            - path: tiny_0.mcap
              starting_time:
                nanoseconds_since_epoch: 5
              duration:
                nanoseconds: 10
              message_count: 2
          custom_data: ~
          ros_distro: jazzy""")


def test_writer_is_deterministic_and_safe_to_close(tmp_path):
    msgs = scenario(60)
    a = write_bag(tmp_path / 'a' / 'bag', msgs, config={'config': 'x'})
    b = write_bag(tmp_path / 'b' / 'bag', msgs, config={'config': 'x'})
    assert (tmp_path /
    'a/bag/bag_0.mcap').read_bytes() == (tmp_path /
     'b/bag/bag_0.mcap').read_bytes()
    assert (tmp_path /
    'a/bag/metadata.yaml').read_bytes() == (tmp_path /
     'b/bag/metadata.yaml').read_bytes()
    a.close()  # closed by the context manager already: a no-op
    assert a.closed
    with pytest.raises(ValueError):
        a.write('/clock', cdr.clock(1), 1)
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'a' / 'bag')
    with BagWriter(tmp_path / 'c') as bag:
        assert bag.add_topic('/x', CLK) == bag.add_topic('/x', 'rosgraph_msgs/Clock')
        with pytest.raises(KeyError):
            bag.write('/unknown', b'', 0)
        with pytest.raises(ValueError):
            bag.add_metadata('rosbag2', {'a': 'b'})
    empty = yaml.safe_load((tmp_path / 'c/metadata.yaml').read_text()
                           )['rosbag2_bagfile_information']
    assert empty['message_count'] == 0 and empty['starting_time']['nanoseconds_since_epoch'] == INT64_MAX


# ------------------------------------------------------------------------- fast reader

def test_fast_arrays_match_rclpy(sample):
    d, msgs = sample
    js = read_topic_arrays(d, '/joint_states')
    ref = [m for topic, _t, _time, m in read_bag(d, topics=['/joint_states'])]
    assert len(js) == len(ref) == 200 and js.names == NAMES and js.info['frame_id'] == ''
    for k in ('position', 'velocity', 'effort'):
        assert np.array_equal(js[k], np.array([getattr(m, k) for m in ref]))
    assert np.array_equal(js.stamp_ns, [m.header.stamp.sec * 10**
                          9 + m.header.stamp.nanosec for m in ref])
    assert np.array_equal(js.log_time_ns, [t for tp, _, t, _ in msgs if tp == '/joint_states'])
    cmd = read_topic_arrays(d, '/arm/command')
    assert cmd.stamp_ns is None and cmd.info['dims'] == [('u', 2, 2)]
    assert np.array_equal(cmd['data'], np.array(
        [m.data for tp, _, _, m in msgs if tp == '/arm/command']))
    clk = read_topic_arrays(d, '/clock')
    assert np.array_equal(clk.stamp_ns, clk.log_time_ns) and clk.arrays == {}


def test_fast_arrays_with_changing_layout(tmp_path):
    # frame_id lengths vary (other message sizes / offsets) -> per-message path, same result
    frames = ['', 'a', 'base_link', 'w']
    msgs = [js_msg(k * 10, [k, k + 0.5], frame_id=frames[k % 4], names=['j1', 'j2'])
                   for k in range(40)]
    with BagWriter(tmp_path / 'var', chunk_size=512) as bag:
        bag.add_topic('/js', JS)
        for k, m in enumerate(msgs):
            bag.write('/js', cdr.serialize(m), k * 10)
        bag.add_topic('/bad', JS)
        bag.write('/bad', cdr.serialize(js_msg(0, [1.0], names=['a'])), 0)
        bag.write('/bad', cdr.serialize(js_msg(1, [1.0], names=['b'])), 1)
    arr = read_topic_arrays(tmp_path / 'var', '/js')
    assert np.array_equal(arr['position'], [m.position for m in msgs])
    assert np.array_equal(arr['velocity'], [m.velocity for m in msgs])
    with pytest.raises(ValueError):
        read_topic_arrays(tmp_path / 'var', '/bad')
    with pytest.raises(KeyError):
        read_topic_arrays(tmp_path / 'var', '/nope')


def test_fast_reader_speed(tmp_path):
    n = 100_000
    names = [f'joint_{i}' for i in range(6)]
    q = np.random.default_rng(1).standard_normal((n, 6))
    with BagWriter(tmp_path / 'big') as bag:
        bag.add_topic('/joint_states', JS)
        for i in range(n):
            bag.write(
    '/joint_states',
    cdr.joint_state(
        i * 1000,
        names,
        q[i],
        q[i],
        q[i]),
         i * 1000)
    t0 = time.perf_counter()
    arr = read_topic_arrays(tmp_path / 'big', '/joint_states')
    elapsed = time.perf_counter() - t0
    assert np.array_equal(arr['position'], q) and np.array_equal(arr.stamp_ns, np.arange(n) * 1000)
    assert elapsed < 3.0, f'{n} messages took {elapsed:.2f} s'  # ~0.1 s measured; 1e6 in ~1 s


# ---------------------------------------------------------------------------- recovery

def chunk_ends_and_counts(path):
    """(end offset, messages) of every chunk of a finished file, in file order."""
    out = []
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


def test_recover_truncated_files(sample, tmp_path):
    d, msgs = sample
    src = d / 'run_0.mcap'
    data = src.read_bytes()
    ends = chunk_ends_and_counts(src)
    cuts = [300, ends[0][0] - 1, ends[0][0], ends[2][0] + 1, (ends[4][0] + ends[5][0]) // 2,
            ends[-1][0], len(data) - 1]
    raws = [cdr.serialize(m) for *_x, m in msgs]
    for k, cut in enumerate(cuts):
        broken = tmp_path / f'cut{k}.mcap'
        broken.write_bytes(data[:cut])
        out = tmp_path / f'rec{k}'
        res = recover(broken, out)
        expected = sum(n for end, n in ends if end <= cut)
        assert res.messages == expected, (cut, res)
        assert res.data_end_seen is (cut == len(data) - 1)  # only the last cut keeps DataEnd
        # a valid, indexed bag again
        with open(out / f'rec{k}_0.mcap', 'rb') as f:
            summary = make_reader(f).get_summary()
        assert summary is not None and summary.statistics.message_count == expected
        got = list(read_raw(out))
        assert [(r.topic, r.log_time_ns, r.data) for r in got] == \
            [(tp, t, raws[i]) for i, (tp, _ty, t, _m) in enumerate(msgs[:expected])]
        info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert info['message_count'] == expected
        if expected:
            assert info['starting_time']['nanoseconds_since_epoch'] == msgs[0][2]
            assert info['duration']['nanoseconds'] == msgs[expected - 1][2] - msgs[0][2]
            assert bag_metadata(out)['arm_ftc.config']['seed'] == '7'
            assert bag_topics(
                out)['/joint_states']['metadata']['topic_type_hash'].startswith('RIHS01_')
    # a complete but damaged chunk (bit flip in its compressed data) is skipped and counted
    with open(src, 'rb') as f:
        ci = make_reader(f).get_summary().chunk_indexes[3]
    damaged = bytearray(data)
    damaged[ci.chunk_start_offset + ci.chunk_length - 20] ^= 0xFF
    (tmp_path / 'damaged.mcap').write_bytes(bytes(damaged))
    res = recover(tmp_path / 'damaged.mcap', tmp_path / 'rec_damaged')
    assert res.bad_chunks == 1 and res.messages == len(msgs) - ends[3][1]
    # the CLI entry point
    assert recover_main([str(tmp_path / 'cut4.mcap'), str(tmp_path / 'cli')]) == 0
    assert recover_main([str(tmp_path / 'nothing.mcap'), str(tmp_path / 'cli2')]) == 1


CHILD = """
import sys, time
from arm_ftc.bag import BagWriter, cdr
bag = BagWriter(sys.argv[1], chunk_size=2048)
bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
bag.add_metadata("arm_ftc.config", {"config": "k: 1"})
for i in range(3000):
    t = i * 1000
    bag.write("/clock", cdr.clock(t), t)
    bag.write("/joint_states", cdr.joint_state(t, ["a", "b"], [i, -i], [0.5, 0.5]), t)
    if i == 1000:
        bag.flush()
print("READY", flush=True)
time.sleep(120)
"""


def test_recover_after_sigkill(tmp_path):
    broken = sigkill_writer(CHILD, tmp_path / 'live')
    with pytest.raises(ValueError, match='recover'):
        next(read_raw(broken))
    res = recover(broken, tmp_path / 'fixed')
    assert 2 * 1001 <= res.messages < 2 * 3000 and not res.data_end_seen and res.bad_chunks == 0
    got = list(read_raw(tmp_path / 'fixed'))
    assert len(got) == res.messages
    for j, r in enumerate(got):
        i = j // 2
        if j % 2 == 0:
            assert (r.topic, r.data) == ('/clock', cdr.clock(i * 1000))
        else:
            assert (r.topic, r.data) == ('/joint_states',
                                         cdr.joint_state(i * 1000, ['a', 'b'], [i, -i], [0.5, 0.5]))
    assert bag_metadata(tmp_path / 'fixed')['arm_ftc.config'] == {'config': 'k: 1'}

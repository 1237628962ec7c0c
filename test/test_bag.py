"""arm_ftc.bag: rosbag2 (Jazzy, MCAP) bags written and read through mcap, opened by all readers."""
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time
import uuid

from arm_ftc.bag import (
    bag_metadata,
    bag_topics,
    BagError,
    BagWriter,
    CONFIG_RECORD,
    read_bag,
    read_payloads,
    read_raw,
    rosbag2,
)
from arm_ftc.bag.rosbag2 import INT64_MAX, parse_qos_profiles
from arm_ftc.core.transforms import JointTransforms
from arm_ftc.messages import (
    clock_message,
    decode_arrays,
    float64_multi_array_bytes,
    joint_state_bytes,
    JointStateCodec,
    MessageError,
    TfMessages,
)
from arm_ftc.nodes.writer_process import (
    _packed, _unpacked, BackgroundBagWriter, BagWriteError)
from conftest import ROOT, subprocess_env
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
import yaml

HERE = Path(__file__).resolve().parent
JS, FMA, CLK = ('sensor_msgs/msg/JointState', 'std_msgs/msg/Float64MultiArray',
                'rosgraph_msgs/msg/Clock')
NAMES = ['shoulder', 'elbow', 'wrist']
QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile'}
CONFIG = {'parameters_yaml': '/**:\n  ros__parameters:\n    lockstep: true\n'}


def read_arrays(bag, topics):
    return {topic: decode_arrays(topic, *found) for topic, found in read_payloads(
        bag, topics).items()}


def read_topic_arrays(bag, topic):
    return read_arrays(bag, [topic])[topic]


def scenario(steps=200, period_ns=1_000_000, t0_ns=3_000_000_000):
    """(topic, type, time, CDR) in the recorder's order: every topic, every step."""
    rng = np.random.default_rng(7)
    rows = []
    for k in range(steps):
        t = t0_ns + k * period_ns
        q = rng.standard_normal(3)
        rows += [('/clock', CLK, t, clock_message(t)),
                 ('/joint_states', JS, t, joint_state_bytes(t, NAMES, q, 2 * q, -3 * q)),
                 ('/arm/command', FMA, t, float64_multi_array_bytes(q[:2], [('tau', 2, 2)]))]
    return rows


def write_bag(directory, rows, writer=BagWriter, **options):
    with writer(directory, **options) as bag:
        bag.add_metadata(CONFIG_RECORD, CONFIG)
        for topic, type_name in (('/clock', CLK), ('/joint_states', JS), ('/arm/command', FMA)):
            bag.add_topic(topic, type_name, [QOS])
        bag.write_many([(topic, data, t) for topic, _, t, data in rows])
    return Path(directory)


@pytest.fixture(scope='module')
def sample(tmp_path_factory):
    rows = scenario()
    return write_bag(tmp_path_factory.mktemp('bags') / 'run', rows, chunk_size=4096), rows


def test_the_encoders_give_the_bytes_a_raw_subscription_delivers():
    """The CDR the codecs and these tests build is byte for byte what DDS delivers."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'  # in-process matching only
    context = rclpy.Context()
    rclpy.init(context=context)
    joint = JointState(name=['a', 'bc'], position=[0.1, -0.2], velocity=[1.0, 2.0])
    joint.header.frame_id, joint.header.stamp.sec, joint.header.stamp.nanosec = 'base', 1, 5
    array = Float64MultiArray(data=[1.0, 2.0, 3.0])
    array.layout.dim = [MultiArrayDimension(label='u,v', size=3, stride=3)]
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 12, 345
    cases = [(JointState, joint, joint_state_bytes(1_000_000_005, ['a', 'bc'], [0.1, -0.2],
                                                   [1.0, 2.0], [], 'base')),
             (Float64MultiArray, array, float64_multi_array_bytes([1, 2, 3], [('u,v', 3, 3)])),
             (Clock, clock, clock_message(12_000_000_345))]
    node = rclpy.create_node('cdr_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        received, publishers = {}, []
        for i, (kind, message, _) in enumerate(cases):
            topic = f'/cdr_probe_{uuid.uuid4().hex[:8]}_{i}'
            node.create_subscription(kind, topic, lambda data, i=i: received.setdefault(i, data),
                                     10, raw=True)
            publishers.append(node.create_publisher(kind, topic, 10))
        deadline = time.monotonic() + 30
        while len(received) < len(cases) and time.monotonic() < deadline:
            for i, (_, message, _) in enumerate(cases):
                if i not in received:
                    publishers[i].publish(message)
            executor.spin_once(timeout_sec=0.05)
        assert len(received) == len(cases), 'the raw subscriptions got nothing within 30 s'
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert [received[i] for i in range(len(cases))] == [expected for *_, expected in cases]


def test_definitions_are_rosbag2s():
    text = rosbag2.message_definition(JS)
    parts = text.split('\n' + '=' * 80 + '\n')
    assert parts[0] == (rosbag2._shares('sensor_msgs')[0] / 'msg/JointState.msg').read_text()
    assert [part.split('\n', 1)[0] for part in parts[1:]] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert rosbag2.message_definition('sensor_msgs/JointState') == text
    assert rosbag2.type_description_hash(JS).startswith('RIHS01_')


def test_round_trip(sample):
    directory, rows = sample
    raw = list(read_raw(directory))
    assert [(m.topic, m.type_name, m.log_time_ns, m.data, m.publish_time_ns) for m in raw] == [
        (topic, type_name, t, data, t) for topic, type_name, t, data in rows]
    messages = list(read_bag(directory, topics=['/joint_states']))
    assert len(messages) == 200 and messages[5].message.name == NAMES
    assert list(messages[5].message.position) == list(
        read_topic_arrays(directory, '/joint_states')['position'][5])
    assert {topic: entry['message_count'] for topic, entry in bag_topics(directory).items()} == {
        '/clock': 200, '/joint_states': 200, '/arm/command': 200}
    assert bag_metadata(directory)[CONFIG_RECORD] == CONFIG


def test_the_mcap_library_reads_it_indexed_and_streamed_with_crcs(sample):
    directory, rows = sample
    with open(directory / 'run_0.mcap', 'rb') as file:
        reader = make_reader(file, validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        assert sum(1 for _ in reader.iter_messages()) == len(rows)
        assert [a.name for a in reader.iter_attachments()] == ['arm_ftc/channels.mcap']
    assert header.profile == 'ros2' and header.library.startswith('arm_ftc.bag/')
    assert {s.name: s.encoding for s in summary.schemas.values()} == {
        CLK: 'ros2msg', JS: 'ros2msg', FMA: 'ros2msg'}
    for schema in summary.schemas.values():
        assert schema.data.decode() == rosbag2.message_definition(schema.name)
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert parse_qos_profiles(channel.metadata['offered_qos_profiles'])[0]['depth'] == 10
        assert channel.metadata['topic_type_hash'] == rosbag2.type_description_hash(
            summary.schemas[channel.schema_id].name)
    statistics = summary.statistics
    assert statistics.message_count == len(rows) and len(summary.chunk_indexes) > 5
    assert (statistics.message_start_time, statistics.message_end_time) == (rows[0][2],
                                                                            rows[-1][2])
    assert {ci.compression for ci in summary.chunk_indexes} == {'zstd'}
    assert [m.name for m in summary.metadata_indexes] == ['rosbag2', CONFIG_RECORD, 'rosbag2']
    with open(directory / 'run_0.mcap', 'rb') as file:
        kinds = [type(r).__name__ for r in StreamReader(file, validate_crcs=True).records]
    assert kinds[:3] == ['Header', 'Metadata', 'Metadata'] and kinds[-1] == 'Footer'
    assert kinds.count('Message') == len(rows) and 'DataEnd' in kinds


def test_rosbags_reads_it(sample):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    directory, rows = sample
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(directory) as reader:
        assert reader.message_count == len(rows)
        assert {c.topic: c.msgtype for c in reader.connections} == {
            topic: type_name for topic, type_name, *_ in rows[:3]}
        got = [(c.topic, t, store.deserialize_cdr(data, c.msgtype)) for c, t, data in
               reader.messages()]
        qos = reader.connections[1].ext.offered_qos_profiles[0]
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, _, t, _ in rows]
    assert got[4][2].name == NAMES and list(got[4][2].position) == list(
        read_topic_arrays(directory, '/joint_states')['position'][1])
    assert (qos.depth, qos.reliability.name) == (10, 'RELIABLE')


def test_foxgloves_mcap_core_reads_it(sample):
    """
    @mcap/core (npm) reads it, indexed and streamed, CRCs checked, where node can load it.

    `make test` installs them (test/js/package.json) into .venv/js where npm is; elsewhere set
    ARM_FTC_MCAP_JS to a directory whose node_modules holds @mcap/core and fzstd.
    """
    modules = Path(os.environ.get('ARM_FTC_MCAP_JS', ROOT / '.venv' / 'js')) / 'node_modules'
    if not shutil.which('node') or not (modules / '@mcap' / 'core').is_dir():
        pytest.skip('node with @mcap/core and fzstd: make test installs them where npm is')
    directory, rows = sample
    out = subprocess.run(['node', str(HERE / 'mcap_core_read.cjs'), str(directory / 'run_0.mcap')],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, 'NODE_PATH': str(modules)})
    assert out.returncode == 0, out.stderr
    result = yaml.safe_load(out.stdout)
    assert (result['indexed'], result['streamed']) == (len(rows), len(rows))
    assert result['profile'] == 'ros2'
    assert result['topics'] == {'/clock': 200, '/joint_states': 200, '/arm/command': 200}


def test_metadata_yaml_is_rosbag2s_version_9(sample):
    directory, rows = sample
    info = yaml.safe_load((directory / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    times = {'starting_time': {'nanoseconds_since_epoch': rows[0][2]},
             'duration': {'nanoseconds': rows[-1][2] - rows[0][2]}}
    assert (info['version'], info['storage_identifier'], info['message_count']) == (9, 'mcap', 600)
    assert (info['starting_time'], info['duration']) == (times['starting_time'], times['duration'])
    assert info['files'] == [{'path': 'run_0.mcap', **times, 'message_count': 600}]
    assert (info['compression_format'], info['custom_data'], info['ros_distro']) == (
        '', {}, 'jazzy')
    joint = info['topics_with_message_count'][1]
    assert joint['message_count'] == 200 and list(joint['topic_metadata']) == [
        'name', 'type', 'serialization_format', 'offered_qos_profiles', 'type_description_hash']
    assert joint['topic_metadata']['offered_qos_profiles'] == [{
        'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
        'deadline': {'sec': 0, 'nsec': 0}, 'lifespan': {'sec': 0, 'nsec': 0},
        'liveliness': 'system_default', 'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False}]
    with open(directory / 'run_0.mcap', 'rb') as file:
        opening, closing = [yaml.safe_load(r.metadata['serialized_metadata']) for r in
                            make_reader(file).iter_metadata() if r.name == 'rosbag2']
    assert opening['message_count'] == 0 and opening['topics_with_message_count'] == []
    assert opening['starting_time']['nanoseconds_since_epoch'] == INT64_MAX
    assert closing == info


def test_rclpy_qos_profiles_and_rosbag2s_duration_rule(tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/a', CLK, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        for t in (50, 70, 40, 90, 30, 35):  # SequentialWriter: running minimum, largest span
            bag.write('/a', clock_message(t), t)
    info = yaml.safe_load((tmp_path / 'bag/metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert (info['starting_time']['nanoseconds_since_epoch'], info['duration']['nanoseconds']) == (
        30, 50)
    assert info['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'][0][
        'reliability'] == 'best_effort'


def test_the_same_calls_give_the_same_bytes_in_the_background_too(tmp_path):
    rows = scenario(300)
    bags = [write_bag(tmp_path / 'a' / 'bag', rows), write_bag(tmp_path / 'b' / 'bag', rows),
            write_bag(tmp_path / 'c' / 'bag', rows, BackgroundBagWriter)]
    for name in ('bag_0.mcap', 'metadata.yaml'):
        assert len({(bag / name).read_bytes() for bag in bags}) == 1


class LibraryWriter(BagWriter):
    """A BagWriter that adds each message with mcap's own Writer.add_message."""

    def _write(self, entries):
        for channel, log_time, publish_time, sequence, data in entries:
            if self._catalog_due:
                self._write_catalog()
            self._mcap.add_message(channel, log_time, bytes(data), publish_time, sequence)
            self._by_channel[channel][1] += 1
            self._start = min(self._start, log_time)
            self._duration = max(self._duration, log_time - self._start)


def test_messages_are_the_bytes_mcaps_add_message_writes(tmp_path):
    """write_many and write_steps, through mcap's chunk builder, across many 4 KB chunks."""
    rows = scenario(300)
    names = ['/clock', '/joint_states', '/arm/command']
    columns = [[data for topic, _, _, data in rows if topic == name] for name in names]
    columns[2][150] = None  # no message
    dropped = 3 * 150 + 2  # its row: three a step
    assert rows[dropped][0] == '/arm/command'
    bags = []
    for writer, how in ((LibraryWriter, 'library'), (BagWriter, 'many'), (BagWriter, 'steps')):
        with writer(tmp_path / how / 'bag', chunk_size=4096) as bag:
            bag.add_metadata(CONFIG_RECORD, CONFIG)
            for topic, type_name in zip(names, (CLK, JS, FMA)):
                bag.add_topic(topic, type_name, [QOS])
            if how == 'steps':
                bag.write_many([(t, d, time_ns) for t, _, time_ns, d in rows[:30]])
                bag.write_steps(names, [column[10:] for column in columns],
                                3_000_000_000 + 10 * 1_000_000, 1_000_000)
            else:
                bag.write_many([(t, d, time_ns) for t, _, time_ns, d in rows[:dropped] +
                                rows[dropped + 1:]])
            bag.write('/clock', clock_message(5), 5, 9, sequence=3)  # earlier, out of order
        bags.append(tmp_path / how / 'bag')
    for name in ('bag_0.mcap', 'metadata.yaml'):
        assert len({(bag / name).read_bytes() for bag in bags}) == 1
    summary = make_reader(open(bags[0] / 'bag_0.mcap', 'rb')).get_summary()
    assert len(summary.chunk_indexes) > 10 and summary.statistics.message_count == 900


def test_the_pipe_carries_a_column_of_one_size_joined_and_any_other_as_it_is():
    """A write_steps column goes to the writer process joined when of one size, else a list."""
    same = [bytes([k]) * 5 for k in range(4)]
    assert _packed(same) == (5, b''.join(same))
    for column in (same, same[:1], same[:2] + [None], [b'ab', b'abc'], [b'', b''], []):
        assert _unpacked(_packed(column)) == column
    for column in (same[:2] + [None], [b'ab', b'abc'], [b'', b''], []):
        assert _packed(column) is column


def test_a_derived_topic_is_written_after_each_step_in_or_out_of_process(tmp_path):
    """The recorder's /tf: write_steps makes it of joint_states, in the writer process too."""
    rows = scenario(300)
    names = ['/clock', '/joint_states', '/arm/command']
    columns = [[data for topic, _, _, data in rows if topic == name] for name in names]
    columns[1][7] = b'\x00\x01\x00\x00'  # in no layout of the codec's: no /tf of it
    # two revolute joints about z (origin turned a quarter about x, then none), one prismatic
    half = 0.5 ** 0.5
    tf = TfMessages(NAMES, NAMES, [('base', 'a'), ('a', 'b'), ('b', 'c')], JointTransforms([
        (0, 0.5, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, half, 0.0, 0.0, half, 0.0, -half, half, 0.0),
        (1, 0.5, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0),
        (2, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)]))
    first_ns, period_ns = 3_000_000_000, 1_000_000
    expected = []
    for k, step in enumerate(zip(*columns)):
        t = first_ns + k * period_ns
        expected += [(name, data, t) for name, data in zip(names, step)]
        if k != 7:
            expected.append(('/tf', tf(step[1], t), t))
    bags = []
    for writer, how in ((BagWriter, 'rows'), (BagWriter, 'steps'), (BackgroundBagWriter, 'bg')):
        bags.append(tmp_path / how / 'bag')
        with writer(bags[-1], chunk_size=4096) as bag:
            for topic, type_name in zip(names, (CLK, JS, FMA)):
                bag.add_topic(topic, type_name, [QOS])
            bag.add_topic('/tf', 'tf2_msgs/msg/TFMessage', [QOS])
            if how == 'rows':
                bag.write_many(expected)
                continue
            bag.derive('/tf', '/joint_states', tf)
            for start, end in ((0, 5), (5, 300)):
                bag.write_steps(names, [column[start:end] for column in columns],
                                first_ns + start * period_ns, period_ns)
    for name in ('bag_0.mcap', 'metadata.yaml'):
        assert len({(bag / name).read_bytes() for bag in bags}) == 1
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    raw = [m for m in read_raw(bags[2]) if m.topic == '/tf']
    assert len(raw) == 299 and raw[7].log_time_ns == first_ns + 8 * period_ns
    got = store.deserialize_cdr(raw[7].data, 'tf2_msgs/msg/TFMessage').transforms
    q = JointStateCodec(NAMES).positions(columns[1][8])
    assert [(t.header.frame_id, t.child_frame_id, t.header.stamp.nanosec) for t in got] == [
        ('base', 'a', 8 * period_ns), ('a', 'b', 8 * period_ns), ('b', 'c', 8 * period_ns)]
    values = [[t.transform.translation.x, t.transform.translation.y, t.transform.translation.z,
               t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
               t.transform.rotation.w] for t in got]
    c0, s0, c1, s1 = np.cos(q[0] / 2), np.sin(q[0] / 2), np.cos(q[1] / 2), np.sin(q[1] / 2)
    # q_o (cos q/2, sin q/2 z) with q_o a quarter turn about x
    np.testing.assert_allclose(values, [
        [0.0, 0.0, 0.3, half * c0, -half * s0, half * s0, half * c0],
        [0.2, 0.0, 0.0, 0.0, 0.0, s1, c1],
        [0.1, 0.0, q[2], 0.0, 0.0, 0.0, 1.0]], rtol=0, atol=1e-15)


def test_a_closed_or_wrong_call_is_refused(tmp_path):
    directory = write_bag(tmp_path / 'bag', scenario(3))
    with pytest.raises(FileExistsError):
        BagWriter(directory)
    for writer in (BagWriter, BackgroundBagWriter):
        with writer(tmp_path / writer.__name__) as bag:
            assert bag.add_topic('/x', CLK) == bag.add_topic('/x', 'rosgraph_msgs/Clock') == 1
            with pytest.raises(KeyError):
                bag.write('/unknown', b'', 0)
        bag.close()  # again: nothing
        with pytest.raises(ValueError, match='closed'):
            bag.write('/x', clock_message(1), 1)
    with BagWriter(tmp_path / 'c') as bag:
        bag.add_topic('/x', CLK)
        with pytest.raises(ValueError, match='bag metadata'):
            bag.add_metadata('rosbag2', {'a': 'b'})
        with pytest.raises(ValueError, match='non-negative'):
            bag.write('/x', b'', -1)
    bag = BackgroundBagWriter(tmp_path / 'd')  # its errors come back from the writer process
    bag.add_topic('/x', CLK)
    bag.write('/x', b'', -1)
    with pytest.raises(BagWriteError, match='/x: MCAP times are non-negative'):
        bag.close()


def test_a_background_writer_that_cannot_write_says_so_in_one_line(tmp_path):
    """With the file size limited as a full disk would, the error comes back from a write."""
    script = (
        'import resource, signal, sys\n'
        'from arm_ftc.nodes.writer_process import BackgroundBagWriter, BagWriteError\n'
        'from arm_ftc.messages import clock_message\n'
        'signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n'
        'resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n'
        'bag = BackgroundBagWriter(sys.argv[1])\n'
        'bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")\n'
        'try:\n'
        '    for k in range(10 ** 6):\n'
        '        bag.write("/clock", clock_message(k), k)\n'
        'except BagWriteError as error:\n'
        '    print(error, k)\n')
    out = subprocess.run([sys.executable, '-c', script, str(tmp_path / 'bag')], text=True,
                         capture_output=True, env=subprocess_env(), timeout=600)
    line, count = out.stdout.strip().rsplit(' ', 1)
    assert out.returncode == 0 and 'Traceback' not in out.stderr, out.stderr
    assert line == f"cannot write {tmp_path / 'bag' / 'bag_0.mcap'}: File too large"
    assert 1000 < int(count) < 10 ** 6


def test_arrays_match_rclpys_messages(sample):
    directory, rows = sample
    arrays = read_arrays(directory, ['/joint_states', '/arm/command', '/clock'])
    joint, command, clock = arrays.values()
    reference = [m.message for m in read_bag(directory, topics=['/joint_states'])]
    assert len(joint) == 200 and joint.names == NAMES and joint.info == {'frame_id': ''}
    for field in ('position', 'velocity', 'effort'):
        assert np.array_equal(joint[field], [getattr(m, field) for m in reference])
    assert np.array_equal(joint.stamp_ns, [t for topic, _, t, _ in rows if topic == '/clock'])
    assert np.array_equal(clock.stamp_ns, clock.log_time_ns) and clock.arrays == {}
    assert command.stamp_ns is None and command.info['dims'] == [('tau', 2, 2)]
    assert np.array_equal(command['data'], joint['position'][:, :2])
    with pytest.raises(KeyError, match='/nope'):
        read_topic_arrays(directory, '/nope')


def test_arrays_of_a_topic_in_two_layouts_are_refused(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/js', JS)
        bag.write('/js', joint_state_bytes(0, ['a'], [1.0], [2.0]), 0)
        bag.write('/js', joint_state_bytes(1, ['b'], [1.0], [2.0]), 1)
    with pytest.raises(MessageError, match='/js: its messages are not all of one layout'):
        read_topic_arrays(tmp_path / 'bag', '/js')


def damaged_copy(sample, tmp_path, where):
    """Copy the sample with one byte flipped at `where(summary)`."""
    directory, _ = sample
    data = bytearray((directory / 'run_0.mcap').read_bytes())
    with open(directory / 'run_0.mcap', 'rb') as file:
        at = where(make_reader(file).get_summary())
    data[at] ^= 0x20
    (tmp_path / 'run').mkdir()
    (tmp_path / 'run' / 'run_0.mcap').write_bytes(data)
    return tmp_path / 'run'


def test_a_flipped_byte_in_a_chunk_is_an_error_naming_the_chunk(sample, tmp_path):
    bag = damaged_copy(sample, tmp_path, lambda s: s.chunk_indexes[2].chunk_start_offset + 200)
    with open(sample[0] / 'run_0.mcap', 'rb') as file:
        index = make_reader(file).get_summary().chunk_indexes[2]
    span = f'bytes {index.chunk_start_offset}-{index.chunk_start_offset + index.chunk_length}'
    for read in (lambda: list(read_raw(bag)), lambda: read_topic_arrays(bag, '/joint_states')):
        with pytest.raises(BagError) as error:
            read()
        assert 'chunk 3 of ' in str(error.value) and span in str(error.value)
        assert '`arm-ftc recover' in str(error.value) and '\n' not in str(error.value)


def test_a_flipped_byte_in_a_message_index_is_an_error(sample, tmp_path):
    def entry(summary):  # the log time of the first entry of chunk 2's index of /joint_states
        return summary.chunk_indexes[1].message_index_offsets[2] + 15
    with pytest.raises(BagError, match='the message index of chunk 2 does not match the chunk'):
        read_topic_arrays(damaged_copy(sample, tmp_path, entry), '/joint_states')


def test_a_flipped_byte_in_the_parameters_is_an_error(sample, tmp_path):
    bag = damaged_copy(sample, tmp_path, lambda s: s.metadata_indexes[1].offset + 60)
    with pytest.raises(BagError, match="metadata record 'arm_ftc.parameters' .* is damaged"):
        bag_metadata(bag)


def test_a_flipped_byte_in_the_summary_is_an_error(sample, tmp_path):
    bag = damaged_copy(sample, tmp_path, lambda summary: -100)  # in the summary offsets
    with pytest.raises(BagError, match='its summary .* is damaged: its CRC does not match'):
        bag_topics(bag)


@pytest.mark.parametrize('keep', [0, 5, 30, 5000, -1])
def test_a_cut_file_names_recover(sample, tmp_path, keep):
    data = (sample[0] / 'run_0.mcap').read_bytes()[:keep]
    (tmp_path / 'cut.mcap').write_bytes(data)
    with pytest.raises(BagError) as error:
        bag_metadata(tmp_path / 'cut.mcap')
    message = str(error.value)
    assert ('not a readable MCAP file' if len(data) < 8 else
            f'ends at byte {len(data)} without the summary') in message
    assert ('arm-ftc recover' in message) is (len(data) >= 8)


def test_garbage_metadata_yaml_is_one_line(sample, tmp_path):
    shutil.copytree(sample[0], tmp_path / 'run')
    for text in ('{[', '7', '[1, 2]', 'rosbag2_bagfile_information: 3'):
        (tmp_path / 'run' / 'metadata.yaml').write_text(text)
        with pytest.raises(BagError, match='metadata.yaml is not rosbag2 metadata'):
            bag_topics(tmp_path / 'run')


def test_close_after_a_failure_raises_once(tmp_path):
    bag = BackgroundBagWriter(tmp_path / 'bag')
    bag._process.kill()  # as a writer process that died would
    bag._process.wait()
    bag.add_topic('/x', CLK)  # handed over: the failure comes back from close()
    with pytest.raises(BagWriteError, match='writer process of .* ended'):
        bag.close()
    bag.close()  # closed: nothing

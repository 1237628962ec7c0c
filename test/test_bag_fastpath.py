"""The BagWriter fast write path: the same MCAP as mcap's own Writer, read back by every reader."""
import io
from pathlib import Path
import struct
import time

from arm_ftc.bag import bag_metadata, BagWriter, cdr, read_raw, read_topic_arrays, recover
from arm_ftc.bag.reader import _decompress
from arm_ftc.bag.writer import LIBRARY, PROFILE
from conftest import sigkill_writer
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
JS, CLK = 'sensor_msgs/msg/JointState', 'rosgraph_msgs/msg/Clock'
TOPICS = [f'/arm{i}/joint_states' for i in range(7)] + ['/clock']
NAMES = ['a', 'b', 'c']
MCAP_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                    'none': CompressionType.NONE}


def js_bytes(k, i):
    q = [k * 0.001 + i, -k * 0.5, float(i)]
    return cdr.joint_state(k * 1000 + i, NAMES, q, q, q)


def recorder_rows(n_steps, dt_ns=1_000_000):
    """The recorder's pattern: one message per topic per step, in a fixed topic order."""
    rows = []
    for k in range(n_steps):
        t = k * dt_ns
        for i, topic in enumerate(TOPICS):
            rows.append((topic, cdr.clock(t) if topic == '/clock' else js_bytes(k, i), t))
    return rows


def open_bag(directory, **kw):
    bag = BagWriter(directory, **kw)
    for topic in TOPICS:
        bag.add_topic(topic, CLK if topic == '/clock' else JS)
    bag.add_metadata('arm_ftc.config', {'config': 'k: 1'})
    return bag


def write_fast(directory, rows, *, batch=None, **kw):
    with open_bag(directory, **kw) as bag:
        if batch is None:
            for topic, data, t in rows:
                bag.write(topic, data, t)
        else:
            for s in range(0, len(rows), batch):
                assert bag.write_many(rows[s:s + batch]) == len(rows[s:s + batch])
    return bag.mcap_path


def mcap_writer_copy(fast_path, rows, *, compression='zstd', chunk_size):
    """The same calls made on ``mcap.writer.Writer`` (schemas, channels and rosbag2 records
    taken from the fast file): the reference implementation's bytes."""
    with open(fast_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    rosbag2 = [r.metadata for r in _metadata_records(fast_path) if r.name == 'rosbag2']
    out = io.BytesIO()
    w = McapWriter(out, chunk_size=chunk_size, compression=MCAP_COMPRESSION[compression],
                   index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                   use_chunking=True, use_statistics=True, use_summary_offsets=True,
                   enable_crcs=True)
    w.start(profile=PROFILE, library=LIBRARY)
    w.add_metadata('rosbag2', rosbag2[0])
    seen = set()
    for cid, ch in summary.channels.items():  # add_topic: a new type's schema, then the channel
        if ch.schema_id not in seen:
            s = summary.schemas[ch.schema_id]
            assert w.register_schema(s.name, s.encoding, s.data) == s.id
            seen.add(s.id)
        assert w.register_channel(ch.topic, ch.message_encoding, ch.schema_id, ch.metadata) == cid
    w.add_metadata('arm_ftc.config', {'config': 'k: 1'})
    cids = {ch.topic: cid for cid, ch in summary.channels.items()}
    for topic, data, t in rows:
        w.add_message(cids[topic], t, data, t, 0)
    w.add_metadata('rosbag2', rosbag2[1])
    w.finish()
    return out.getvalue()


def _metadata_records(path):
    with open(path, 'rb') as f:
        return list(make_reader(f).iter_metadata())


def check_indexes(path, rows):
    """Chunk indexes, message indexes and statistics describe exactly what the chunks hold."""
    by_topic = {}
    for topic, _d, t in rows:
        by_topic.setdefault(topic, []).append(t)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        st = summary.statistics
        assert st.message_count == len(rows) and st.chunk_count == len(summary.chunk_indexes)
        assert (st.message_start_time, st.message_end_time) == (
            min(t for *_x, t in rows), max(t for *_x, t in rows))
        assert st.channel_count == len(summary.channels) == len(TOPICS)
        assert st.schema_count == len(summary.schemas) == 2
        assert st.metadata_count == 3 and st.attachment_count == 0
        assert {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()} == \
            {k: len(v) for k, v in by_topic.items()}
        seen = 0
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset)
            head = f.read(9)
            assert head[0] == 0x06 and struct.unpack('<Q', head[1:])[0] + 9 == ci.chunk_length
            chunk = Chunk.read(ReadDataStream(f))
            assert ci.compressed_size == len(chunk.data)
            assert ci.uncompressed_size == chunk.uncompressed_size
            records = breakup_chunk(chunk, validate_crc=True)  # CRC checked
            data = _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
            assert len(data) == chunk.uncompressed_size
            msgs = [r for r in records if isinstance(r, Message)]
            assert (ci.message_start_time, ci.message_end_time) == (
                min(m.log_time for m in msgs), max(m.log_time for m in msgs))
            # the message index records follow the chunk, one per channel in the chunk
            assert min(ci.message_index_offsets.values()
                       ) == ci.chunk_start_offset + ci.chunk_length
            total = 0
            for cid, off in ci.message_index_offsets.items():
                f.seek(off)
                op, length = struct.unpack('<BQ', f.read(9))
                mi = MessageIndex.read(ReadDataStream(f))
                assert op == 0x07 and mi.channel_id == cid
                total += 9 + length
                expected = [m.log_time for m in msgs if m.channel_id == cid]
                assert [t for t, _o in mi.records] == expected
                # each offset points at that channel's message record in the chunk
                for t, o in mi.records:
                    assert data[o] == 0x05
                    assert struct.unpack_from('<HIQ', data, o + 9)[::2] == (cid, t)
            assert total == ci.message_index_length
            seen += len(msgs)
        assert seen == len(rows)
    # a linear read with CRC validation reaches the footer
    with open(path, 'rb') as f:
        kinds = [type(r).__name__ for r in StreamReader(f, validate_crcs=True).records]
    assert kinds[0] == 'Header' and kinds[-2:] == ['SummaryOffset', 'Footer']
    return summary


def check_readback(directory, rows):
    got = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
           for _s, ch, m in _iter(directory, log_time_order=False)]
    assert got == [(tp, t, t, 0, d) for tp, d, t in rows]
    ordered = [(ch.topic, m.log_time, m.data)
                for _s, ch, m in _iter(directory, log_time_order=True)]
    assert ordered == sorted(((tp, t, d) for tp, d, t in rows), key=lambda r: r[1])
    assert [(r.topic, r.log_time_ns, r.data) for r in read_raw(directory)] == ordered
    js = read_topic_arrays(directory, TOPICS[2])
    ref = [(k, t) for k, (tp, _d, t) in enumerate(r for r in rows if r[0] == TOPICS[2])]
    assert len(js) == len(ref) and js.names == NAMES
    ks = np.array([k for k, _t in ref], dtype=float)
    assert np.array_equal(js['position'][:, 0], ks * 0.001 + 2)
    assert np.array_equal(js['velocity'][:, 1], -ks * 0.5)
    assert np.array_equal(js.log_time_ns, [t for _k, t in ref])
    clk = read_topic_arrays(directory, '/clock')
    assert np.array_equal(clk.stamp_ns, [t for tp, _d, t in rows if tp == '/clock'])
    info = yaml.safe_load((Path(directory) / 'metadata.yaml').read_text()
                          )['rosbag2_bagfile_information']
    assert info['message_count'] == len(rows)
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == {tp: len(rows) // 8 for tp in TOPICS}


def _iter(directory, **kw):
    path = next(Path(directory).glob('*.mcap'))
    with open(path, 'rb') as f:
        yield from make_reader(f).iter_messages(**kw)


# ------------------------------------------------------------------------------- tests

@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
@pytest.mark.parametrize('batch', [None, 8, 1000])
def test_fast_path_equals_mcap_writer_and_reads_back(tmp_path, compression, batch):
    rows = recorder_rows(700)  # 5600 messages, ~ 9 chunks of 64 KiB
    path = write_fast(tmp_path / 'bag', rows, batch=batch, compression=compression,
                      chunk_size=64 * 1024)
    assert path.read_bytes() == mcap_writer_copy(path, rows, compression=compression,
                                                 chunk_size=64 * 1024)
    summary = check_indexes(path, rows)
    assert len(summary.chunk_indexes) > 5
    assert all(ci.compression == ('' if compression == 'none' else compression)
               for ci in summary.chunk_indexes)
    check_readback(tmp_path / 'bag', rows)


def test_exact_chunk_boundary(tmp_path):
    # every record has the same size R; a chunk closes once its size exceeds chunk_size
    data = bytes(72)
    R = 9 + 22 + len(data)
    rows = [(TOPICS[k % 8], data, k * 10) for k in range(8 * 500)]
    for chunk_size, per_chunk in ((40 * R, 41), (40 * R - 1, 40), (40 * R + 1, 41)):
        d = tmp_path / f'c{chunk_size}'
        with BagWriter(d, chunk_size=chunk_size, compression='none') as bag:
            for topic in TOPICS:
                bag.add_topic(topic, CLK)
            bag.write('/clock', data, 0)      # the first chunk also holds schemas / channels:
            bag.flush()                        # close it on its own
            bag.add_metadata('arm_ftc.config', {'config': 'k: 1'})
            bag.write_many(rows)
        path = next(d.glob('*.mcap'))
        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        sizes = [ci.uncompressed_size for ci in summary.chunk_indexes[1:]]
        assert sizes[:-1] == [per_chunk * R] * (len(sizes) - 1)
        assert sizes[-1] == (len(rows) % per_chunk or per_chunk) * R
        assert summary.statistics.message_count == len(rows) + 1
        got = [(ch.topic, m.log_time, m.data) for _s, ch, m in _iter(d)]
        assert got == [('/clock', 0, data)] + [(tp, t, dd) for tp, dd, t in rows]
        # and mcap's own Writer makes the same chunks
        ref = io.BytesIO()
        w = McapWriter(ref, chunk_size=chunk_size, compression=CompressionType.NONE)
        w.start(PROFILE, LIBRARY)
        recs = _metadata_records(path)
        w.add_metadata('rosbag2', recs[0].metadata)
        sid = w.register_schema(CLK, summary.schemas[1].encoding, summary.schemas[1].data)
        for cid, ch in summary.channels.items():
            w.register_channel(ch.topic, ch.message_encoding, sid, ch.metadata)
        w.add_message(8, 0, data, 0)
        w.flush()
        w.add_metadata('arm_ftc.config', {'config': 'k: 1'})
        for tp, dd, t in rows:
            w.add_message(TOPICS.index(tp) + 1, t, dd, t)
        w.add_metadata('rosbag2', recs[-1].metadata)
        w.finish()
        assert path.read_bytes() == ref.getvalue()


def test_write_many_equals_write_and_is_deterministic(tmp_path):
    rows = recorder_rows(300)
    a = write_fast(tmp_path / 'a' / 'bag', rows, chunk_size=8192)
    b = write_fast(tmp_path / 'b' / 'bag', rows, batch=8, chunk_size=8192)
    c = write_fast(tmp_path / 'c' / 'bag', rows, batch=len(rows), chunk_size=8192)
    with open_bag(tmp_path / 'd' / 'bag', chunk_size=8192) as bag:  # any iterable of rows
        assert bag.write_many(iter(rows)) == len(rows)
    assert bag.mcap_path.read_bytes() == a.read_bytes()
    assert a.read_bytes() == b.read_bytes() == c.read_bytes()
    assert (tmp_path / 'a/bag/metadata.yaml').read_bytes() == \
        (tmp_path / 'b/bag/metadata.yaml').read_bytes()
    with open_bag(tmp_path / 'gen') as bag:
        assert bag.write_many(r for r in rows[:16]) == 16
        assert bag.write_many([]) == 0


def test_info_and_argument_handling(tmp_path):
    with BagWriter(tmp_path / 'x', chunk_size=256) as bag:
        bag.add_topic('/a', CLK)
        bag.add_topic('/b', JS)
        times = [50, 70, 40, 90, 30, 35, 100]  # not monotonic: rosbag2's duration rule
        for k, t in enumerate(times):
            bag.write('/a' if k % 2 else '/b', b'x' * k, t)
            info = bag.info  # mid-chunk and across chunk boundaries
            start, dur = times[0], 0
            for u in times[:k + 1]:
                start = min(start, u)
                dur = max(dur, u - start)
            assert (
    info.starting_time_ns,
    info.duration_ns,
    info.message_count) == (
        start,
        dur,
         k + 1)
        assert {t.name: t.message_count for t in bag.info.topics} == {'/a': 3, '/b': 4}
        # other argument types, as int() takes them; payloads by their raw bytes
        bag.write(
    '/a',
    memoryview(
        np.arange(
            3,
            dtype='<f8')),
            np.int64(7),
            8.9,
             sequence=np.uint32(3))
        bag.write('/a', bytearray(b'ba'), 9.5)
        bag.write_many([('/a', memoryview(b'mv'), np.uint64(11)), ('/b', b'', 12)])
        with pytest.raises(ValueError, match='non-negative'):
            bag.write('/a', b'', -1)
        with pytest.raises(ValueError, match='non-negative'):
            bag.write('/a', b'', 1, -1)
        with pytest.raises(ValueError, match='non-negative'):
            bag.write('/nope', b'', -1)   # bad times are reported before an unknown topic
        with pytest.raises(KeyError):
            bag.write('/nope', b'', 1)
        with pytest.raises(KeyError):
            bag.write_many([('/a', b'ok', 13), ('/nope', b'', 14)])
        with pytest.raises(struct.error):
            bag.write('/a', b'', 1, sequence=2**32)
    msgs = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _s, ch, m in _iter(tmp_path / 'x', log_time_order=False)][len(times):]
    assert msgs == [('/a', 7, 8, 3, np.arange(3, dtype='<f8').tobytes()), ('/a', 9, 9, 0, b'ba'),
                    ('/a', 11, 11, 0, b'mv'), ('/b', 12, 12, 0, b''), ('/a', 13, 13, 0, b'ok')]
    with pytest.raises(ValueError, match='closed'):
        bag.write('/a', b'', 1)
    with pytest.raises(ValueError, match='closed'):
        bag.write_many([('/a', b'', 1)])
    with pytest.raises(ValueError, match='closed'):
        bag.flush()


CHILD = """
import sys, time
from arm_ftc.bag import BagWriter, cdr
bag = BagWriter(sys.argv[1], chunk_size=4096)
topics = ["/clock"] + [f"/js{i}" for i in range(7)]
bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
for t in topics[1:]:
    bag.add_topic(t, "sensor_msgs/msg/JointState")
bag.add_metadata("arm_ftc.config", {"config": "k: 2"})
for k in range(4000):
    t = k * 1000
    bag.write_many([(tp, cdr.clock(t) if i == 0 else cdr.joint_state(t, ["a"], [k], [i]), t)
                    for i, tp in enumerate(topics)])
    if k == 1500:
        bag.flush()
print("READY", flush=True)
time.sleep(120)
"""


def test_recover_fast_path_after_sigkill(tmp_path):
    broken = sigkill_writer(CHILD, tmp_path / 'live')
    # also cut it mid-record: the torn tail is dropped
    data = broken.read_bytes()
    torn = tmp_path / 'torn.mcap'
    torn.write_bytes(data[:len(data) - 1000])
    counts = []
    for src, out in ((broken, tmp_path / 'fixed'), (torn, tmp_path / 'fixed_torn')):
        res = recover(src, out)
        assert 8 * 1501 <= res.messages < 8 * 4000  # everything up to the flush, and more
        assert not res.data_end_seen and res.bad_chunks == 0
        got = list(read_raw(out))
        assert len(got) == res.messages
        for j, r in enumerate(got):
            k, i = divmod(j, 8)
            assert r.log_time_ns == k * 1000
            assert r.data == (cdr.clock(k * 1000) if i == 0 else
                              cdr.joint_state(k * 1000, ['a'], [k], [i]))
        js = read_topic_arrays(out, '/js3')
        assert np.array_equal(js['position'][:, 0], np.arange(len(js)))
        assert len(js) == (res.messages + 3) // 8  # /js3 is the 5th topic of a step
        assert bag_metadata(out)['arm_ftc.config'] == {'config': 'k: 2'}
        counts.append(res.messages)
    assert counts[1] < counts[0]  # the torn chunk is lost, the ones before it are not


def test_fast_path_is_several_times_faster_than_mcap_add_message(tmp_path):
    data = bytes(range(72))
    n = 40_000
    rows = [(TOPICS[k % 8], data, (k // 8) * 1000) for k in range(n)]

    def fast():
        with open_bag(tmp_path / f'f{time.perf_counter_ns()}') as bag:
            w = bag.write
            t0 = time.perf_counter()
            for topic, d, t in rows:
                w(topic, d, t)
            return time.perf_counter() - t0

    def reference():
        w = McapWriter(io.BytesIO(), chunk_size=768 * 1024)
        w.start()
        sid = w.register_schema(JS, 'ros2msg', b'')
        cids = {tp: w.register_channel(tp, 'cdr', sid) for tp in TOPICS}
        t0 = time.perf_counter()
        for topic, d, t in rows:
            w.add_message(cids[topic], t, d, t, 0)
        w.finish()
        return time.perf_counter() - t0

    fast_s = min(fast() for _ in range(3))
    ref_s = min(reference() for _ in range(3))
    assert fast_s * 2 < ref_s, (fast_s, ref_s)  # ~4-6x measured

"""`arm-ftc recover` on damaged copies of bags, and a recording that fills its disk."""
import os
from pathlib import Path
import resource
import signal
import subprocess
import sys
import time

from arm_ftc.bag import bag_metadata, bag_topics, CONFIG_RECORD, read_raw, recover
from arm_ftc.cli import main as cli_main
from arm_ftc.nodes import writer_process
from bag_rows import LOCKSTEP, open_bag, step_rows, TOPICS
from conftest import CONFIG, sigkill_writer, subprocess_env
from mcap.reader import make_reader
import pytest


@pytest.fixture(scope='module')
def finished(tmp_path_factory):
    """Write a finished bag of 900 steps in two chunks."""
    directory = tmp_path_factory.mktemp('finished') / 'run'
    with open_bag(directory, chunk_size=300_000) as bag:
        for k in range(900):
            bag.write_many(step_rows(k))
    path = directory / 'run_0.mcap'
    with open(path, 'rb') as file:
        chunks = make_reader(file).get_summary().chunk_indexes
    assert len(chunks) == 2
    return path, chunks


def messages_of(bag):
    return [(m.topic, m.log_time_ns, m.data) for m in read_raw(bag)]


def expected(steps):
    return [row for k in steps for row in sorted(step_rows(k), key=lambda r: 0)]


def run_cli(capsys, *argv):
    """Run `arm-ftc ARGV` in this process; return (exit status, stdout, stderr)."""
    status = cli_main([str(a) for a in argv])
    out = capsys.readouterr()
    return status, out.out, out.err


def run_recover(capsys, *argv):
    return run_cli(capsys, 'recover', *argv)


def copy_with(tmp_path, path, change):
    data = bytearray(path.read_bytes())
    data = change(data) or data
    (tmp_path / 'broken.mcap').write_bytes(bytes(data))
    return tmp_path / 'broken.mcap'


def chunk_steps(chunks, number):
    """Return the steps whose messages chunk `number` holds, whole or in part."""
    index = chunks[number]
    return range(index.message_start_time // 1_000_000, index.message_end_time // 1_000_000 + 1)


def test_an_intact_bag_loses_nothing(finished, tmp_path, capsys):
    status, out, _ = run_recover(capsys, finished[0], tmp_path / 'new')
    assert status == 0 and out.strip().endswith('lost nothing')
    assert messages_of(tmp_path / 'new') == [(t, time_ns, d) for t, d, time_ns in expected(
        range(900))]
    assert bag_metadata(tmp_path / 'new')[CONFIG_RECORD] == LOCKSTEP


def test_a_flipped_byte_in_the_parameters_loses_them_alone(finished, tmp_path, capsys):
    path, _ = finished
    with open(path, 'rb') as file:
        record = make_reader(file).get_summary().metadata_indexes[1]
    assert record.name == CONFIG_RECORD
    broken = copy_with(tmp_path, path, lambda d: d.__setitem__(record.offset + 70,
                                                               d[record.offset + 70] ^ 1))
    status, out, _ = run_recover(capsys, broken, tmp_path / 'new')
    assert status == 1
    assert (f'lost bytes {record.offset}-{record.offset + record.length} ({record.length} bytes):'
            f" the metadata record '{CONFIG_RECORD}' is damaged (its CRC does not match)") in out
    assert len(messages_of(tmp_path / 'new')) == 900 * len(TOPICS)
    assert CONFIG_RECORD not in bag_metadata(tmp_path / 'new')


def test_a_flipped_byte_in_a_records_length_resumes_at_the_next_chunk(finished, tmp_path, capsys):
    path, chunks = finished
    with open(path, 'rb') as file:
        record = make_reader(file).get_summary().metadata_indexes[1]
    broken = copy_with(tmp_path, path, lambda d: d.__setitem__(record.offset + 3, 0x40))
    status, out, _ = run_recover(capsys, broken, tmp_path / 'new')
    assert status == 1 and 'unreadable records' in out
    assert f'-{chunks[0].chunk_start_offset} (' in out  # resumed at the first chunk
    assert len(messages_of(tmp_path / 'new')) == 900 * len(TOPICS)


@pytest.mark.parametrize('finish', [True, False], ids=['finished', 'killed'])
def test_a_flipped_byte_in_chunk_1_of_2_keeps_chunk_2(finished, tmp_path, capsys, finish):
    """Chunk 1 holds the schemas and channels; the catalog (and a summary) still has them."""
    path, chunks = finished
    first, second = chunks
    data_end = second.chunk_start_offset + second.chunk_length + second.message_index_length

    def damage(data):
        data[first.chunk_start_offset + 5000] ^= 0x10
        return data if finish else data[:data_end]  # killed: no DataEnd, no summary
    status, out, _ = run_recover(capsys, copy_with(tmp_path, path, damage), tmp_path / 'new')
    start, end = first.chunk_start_offset, first.chunk_start_offset + first.chunk_length
    lost = sum(1 for k in chunk_steps(chunks, 0) for _ in TOPICS)
    assert status == 1
    assert f'lost bytes {start}-{end} ({end - start} bytes): a damaged chunk' in out
    got = messages_of(tmp_path / 'new')
    assert f': {len(TOPICS) * 900 - len(got)} messages\n' in out  # counted by its index
    assert 0 < len(got) <= len(TOPICS) * 900 - lost + len(TOPICS)
    assert got == [(t, time_ns, d) for t, d, time_ns in expected(range(900))][-len(got):]


@pytest.mark.parametrize('cut', [0.3, 0.55, 0.999])
def test_a_cut_file_ends_at_its_last_complete_step(finished, tmp_path, capsys, cut):
    path, chunks = finished
    size = int(path.stat().st_size * cut)
    status, out, _ = run_recover(capsys, copy_with(tmp_path, path, lambda d: d[:size]),
                                 tmp_path / 'new')
    kept = [index for index in chunks if index.chunk_start_offset + index.chunk_length <= size]
    assert status == 1 and 'a record cut off by the end of the file' in out
    counts = {topic: entry['message_count'] for topic, entry in bag_topics(tmp_path / 'new')
              .items()}
    assert len(set(counts.values())) == 1  # whole steps only
    if kept:
        assert counts['/clock'] >= chunk_steps(chunks, len(kept) - 1)[-1]
    assert ('messages after the last complete step' in out) is (len(kept) == 1)  # mid-step
    assert messages_of(tmp_path / 'new') == [(t, time_ns, d) for t, d, time_ns in expected(
        range(counts['/clock']))]


CHILD = """
import sys, time
sys.path.insert(0, {test!r})
from bag_rows import open_bag, step_rows
bag = open_bag(sys.argv[1], chunk_size=8192)
for k in range(600):
    bag.write_many(step_rows(k))
    if k == 200:
        bag.flush()
print("READY", flush=True)
time.sleep(120)
"""


def test_a_sigkilled_recording_is_recovered_to_its_last_complete_step(tmp_path, capsys):
    broken = sigkill_writer(CHILD.format(test=str(Path(__file__).parent)), tmp_path / 'live')
    status, out, _ = run_recover(capsys, broken, tmp_path / 'new')
    counts = {entry['message_count'] for entry in bag_topics(tmp_path / 'new').values()}
    assert status in (0, 1) and len(counts) == 1 and 201 <= counts.pop() < 600
    steps = len(messages_of(tmp_path / 'new')) // len(TOPICS)
    assert messages_of(tmp_path / 'new') == [(t, time_ns, d) for t, d, time_ns in expected(
        range(steps))]
    assert bag_metadata(tmp_path / 'new')[CONFIG_RECORD] == LOCKSTEP


BACKGROUND_CHILD = """
import sys, time
sys.path.insert(0, {test!r})
from arm_ftc.bag import CONFIG_RECORD
from arm_ftc.nodes.writer_process import BackgroundBagWriter
from bag_rows import LOCKSTEP, step_rows, TOPICS
bag = BackgroundBagWriter(sys.argv[1])
bag.add_metadata(CONFIG_RECORD, LOCKSTEP)
for topic in TOPICS:
    bag.add_topic(topic, 'rosgraph_msgs/msg/Clock' if topic == '/clock' else
                  'sensor_msgs/msg/JointState')
for k in range(3000):
    bag.write_many(step_rows(k))
print("READY", bag._process.pid, flush=True)
time.sleep(120)
"""


def test_the_writer_process_of_a_killed_recorder_keeps_what_it_was_handed(tmp_path, capsys):
    script = BACKGROUND_CHILD.format(test=str(Path(__file__).parent))
    parent = subprocess.Popen([sys.executable, '-c', script, str(tmp_path / 'live')],
                              stdout=subprocess.PIPE, env=subprocess_env(), text=True)
    try:
        ready, child = parent.stdout.readline().split()
    finally:
        parent.kill()
        parent.wait(timeout=30)
    deadline = time.monotonic() + 120
    while Path(f'/proc/{child}').exists() and time.monotonic() < deadline:
        time.sleep(0.05)  # the writer process writes its open chunk, then exits
    assert ready == 'READY' and not Path(f'/proc/{child}').exists()
    status, out, _ = run_recover(capsys, tmp_path / 'live', tmp_path / 'new')
    steps = len(messages_of(tmp_path / 'new')) // len(TOPICS)
    # lost: what had not reached the pipe, at most the batch being filled and those queued
    unsent = (writer_process._QUEUED + 2) * writer_process._BATCH // len(TOPICS)
    assert status == 0 and 3000 - unsent <= steps <= 3000, out
    assert messages_of(tmp_path / 'new') == [(t, time_ns, d) for t, d, time_ns in expected(
        range(steps))]


def test_what_cannot_be_recovered_is_one_line_and_exit_2(finished, tmp_path, capsys):
    (tmp_path / 'empty.mcap').write_bytes(b'')
    cases = {tmp_path / 'nothing.mcap': 'No such file', finished[0]: '--overwrite replaces it',
             tmp_path / 'empty.mcap': 'not a readable MCAP'}
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'metadata.yaml').write_text('x')
    for source, says in cases.items():
        status, out, err = run_recover(capsys, source, tmp_path / 'taken')
        assert (status, out, err.count('\n')) == (2, '', 1) and says in err, err


def test_a_recording_that_fills_its_disk_ends_as_a_fault_that_names_recover(tmp_path, capsys):
    """The .mcap file may not grow past 1 MB, as on a full disk (RLIMIT_FSIZE)."""
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))
    bag = tmp_path / 'run'
    sim = subprocess.run(
        [sys.executable, '-m', 'arm_ftc.cli', 'sim', '--params-file',
         str(CONFIG / 'example1_proposed.yaml'), '--duration', '5', '--output', str(bag)],
        preexec_fn=limit, capture_output=True, text=True, env=subprocess_env(), timeout=600,
        cwd=tmp_path)
    mcap = bag / 'run_0.mcap'
    assert sim.returncode == 1 and 'Traceback' not in sim.stdout + sim.stderr, sim.stderr
    assert (f'FAULT: recorder: cannot write {mcap}: File too large; the bag ends at its last '
            f'complete chunk: `arm-ftc recover {mcap} OUT_DIR` makes a new bag of it'
            ) in sim.stdout
    status, out, err = run_cli(capsys, 'report', bag, '--out', tmp_path / 'figures')
    assert (status, out, err.count('\n')) == (2, '', 1), err
    assert 'without the summary that closes a bag' in err
    assert f'`arm-ftc recover {mcap} OUT_DIR`' in err
    assert recover(mcap, tmp_path / 'new').messages > 0
    counts = {entry['message_count'] for entry in bag_topics(tmp_path / 'new').values()}
    assert len(counts) == 1 and counts.pop() > 100
    assert os.path.getsize(mcap) <= 1_000_000


def test_a_run_recovered_around_a_lost_chunk_keeps_its_steps_aligned(tmp_path):
    """The steps on either side of the lost chunk load as they were: rows are steps, not counts."""
    from arm_ftc.analysis.run import load_run
    from arm_ftc.runner import run_graph
    import numpy as np
    run_graph(str(CONFIG / 'example1_proposed.yaml'), {'duration': 3.0}, output=tmp_path / 'run')
    path = tmp_path / 'run' / 'run_0.mcap'
    with open(path, 'rb') as file:
        middle = make_reader(file).get_summary().chunk_indexes[1]
    damaged = bytearray(path.read_bytes())
    damaged[middle.chunk_start_offset + 1000] ^= 0x01
    (tmp_path / 'broken.mcap').write_bytes(bytes(damaged))
    assert recover(tmp_path / 'broken.mcap', tmp_path / 'new').losses
    whole, kept = load_run(tmp_path / 'run'), load_run(tmp_path / 'new')
    rows = np.searchsorted(whole.t, kept.t)
    assert 1000 < len(kept.t) < len(whole.t) and np.array_equal(whole.t[rows], kept.t)
    for name in ('q', 'xd', 'alpha1', 'tau', 'theta_hat', 'x1_tilde'):
        assert np.array_equal(kept[name], whole[name][rows]), name
    steps = np.rint(kept.t * 1000).astype(int)
    later = np.isin(steps + 1, steps)  # psi comes from the next step, where the bag has it
    unknown = np.isnan(kept['psi']).any(axis=1)
    assert np.array_equal(kept['psi'][~unknown], whole['psi'][rows][~unknown])
    # psi is unknown only where the next step's joint_states is lost: at the end, and before
    # the gap unless that joint_states survived in an intact chunk (a chunk may split a step)
    assert not (unknown & later).any() and unknown[-1]


def test_a_urdf_runs_bag_keeps_every_step(tmp_path):
    """robot_description and /tf_static, written once at t = 0, are no per-step topics."""
    from arm_ftc.runner import run_graph
    run_graph(str(CONFIG / 'example1_urdf_proposed.yaml'), {'duration': 0.2},
              output=tmp_path / 'run')
    assert recover(tmp_path / 'run', tmp_path / 'new').losses == []
    counts = {topic: entry['message_count'] for topic, entry in
              bag_topics(tmp_path / 'new').items()}
    once = {topic: counts.pop(topic) for topic in ('/robot_description', '/tf_static')}
    assert once == {'/robot_description': 1, '/tf_static': 1} and set(counts.values()) == {200}, (
        once, counts)


def test_a_damaged_magic_loses_nothing_else(finished, tmp_path, capsys):
    broken = copy_with(tmp_path, finished[0], lambda d: d.__setitem__(1, ord('X')))
    status, out, _ = run_recover(capsys, broken, tmp_path / 'new')
    assert status == 1 and 'lost bytes 0-8: the MCAP magic is damaged' in out, out
    assert messages_of(tmp_path / 'new') == [(t, time_ns, d) for t, d, time_ns in expected(
        range(900))]
    noise = copy_with(tmp_path, finished[0], lambda d: bytes(len(d)))
    status, out, err = run_recover(capsys, noise, tmp_path / 'other')
    assert (status, err) == (2, f'arm-ftc recover: {noise}: not a readable MCAP file (it does '
                                'not begin with the MCAP magic), and no record of it is intact\n')


def test_a_recovered_run_without_its_parameters_is_named_so(tmp_path):
    from arm_ftc.analysis.report import load, ReportError
    from arm_ftc.runner import run_graph
    run_graph(str(CONFIG / 'example1_proposed.yaml'), {'duration': 0.1}, output=tmp_path / 'run')
    path = tmp_path / 'run' / 'run_0.mcap'
    with open(path, 'rb') as file:
        record = next(index for index in make_reader(file).get_summary().metadata_indexes
                      if index.name == CONFIG_RECORD)
    broken = copy_with(tmp_path, path, lambda d: d.__setitem__(record.offset + 70,
                                                               d[record.offset + 70] ^ 1))
    assert len(recover(broken, tmp_path / 'new').losses) == 1
    with pytest.raises(ReportError) as error:
        load(tmp_path / 'new')
    assert str(error.value) == (
        f"{tmp_path / 'new'}: a bag of arm_ftc without its arm_ftc.parameters metadata record "
        "(the run's parameters), lost to damage before `arm-ftc recover`; the report needs them")


def test_recover_onto_a_full_disk_leaves_no_half_written_bag(finished, tmp_path):
    """The new .mcap may not grow past 20 kB, as on a full disk (RLIMIT_FSIZE)."""
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    done = subprocess.run([sys.executable, '-m', 'arm_ftc.cli', 'recover', str(finished[0]),
                           str(tmp_path / 'new')], preexec_fn=limit, capture_output=True,
                          text=True, env=subprocess_env(), timeout=300)
    mcap = tmp_path / 'new' / 'new_0.mcap'
    assert (done.returncode, done.stdout, done.stderr) == (2, '', (
        f'arm-ftc recover: cannot write {mcap}: File too large; the part written is removed: '
        'free some space, or recover into another directory\n'))
    assert sorted(p.name for p in (tmp_path / 'new').iterdir()) == ['.arm_ftc.lock']

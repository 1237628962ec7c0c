"""
Each node in its own process: a peer that dies, Ctrl-C, and a teardown that hangs.

The survivors of a killed peer name what they wait for and exit non-zero instead of hanging; on
Ctrl-C every node exits 0, once the recorder has the step under way whole, even from a node the
machine delays; the SIGINT of a terminal and the one ros2 launch forwards are one Ctrl-C, and a
later second Ctrl-C ends that wait at once. Either way the recorder's bag keeps the
steps made, and a bag that ends on a step received in part says so in one line (the recorder's
count of such steps is also tested on its own). A node whose teardown hangs after its run
still exits with the run's status, and says where it hung.
"""
import os
import re
import signal
import subprocess
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run, run_info
from arm_ftc.bag.reader import bag_topics
from arm_ftc.nodes.recorder import RecorderNode
from arm_ftc.nodes.spinning import SAME_STOP
from arm_ftc.runner import graph_context, ros_arguments
from conftest import CONFIG, NodeProcesses, ros_domain_id, subprocess_env
import numpy as np
import pytest

NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')
STARTED_BYTES = 200_000  # bag bytes on disk: the run is some hundred steps in
START_TIMEOUT = 120.0  # s for five processes to start and find each other, however loaded
# The plant also gives its peers peer_timeout to appear, and five processes that start at once
# on a loaded machine can be seconds apart: PEER_TIMEOUT where no test waits it out.
PEER_TIMEOUT = 30.0
LAUNCH_DELAY = 0.2  # s from the terminal's SIGINT to the one ros2 launch forwards (< SAME_STOP)


def node_command(node, bag, peer_timeout):
    return [sys.executable, '-m', f'arm_ftc.nodes.{node}', '--ros-args',
            '--params-file', str(CONFIG / 'example1_proposed.yaml'),
            '-p', 'duration:=600.0', '-p', f'peer_timeout:={peer_timeout}',
            '-p', 'wait_for_recorder:=true',
            '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true']


def start_graph(bag, folder, domain_id, peer_timeout, plant_last=False):
    """
    Start the five nodes, each in its own process, at once.

    With plant_last, the plant starts only once the recorder made its bag, so that the plant's
    wait for its peers starts when they are (nearly) up, however slowly processes start.
    """
    env = subprocess_env(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    first = [n for n in NODES if not (plant_last and n == 'plant')]
    processes = NodeProcesses({n: node_command(n, bag, peer_timeout) for n in first}, env, folder)
    if plant_last:
        with processes.killed_on_error():
            deadline = time.monotonic() + START_TIMEOUT
            while not list(bag.glob('*.mcap')):
                assert time.monotonic() < deadline and not processes.poll(), (
                    f'no bag after {START_TIMEOUT:g} s\n{processes.report()}')
                time.sleep(0.1)
            processes.start('plant', node_command('plant', bag, peer_timeout))
    return processes


def wait_until_under_way(processes, bag):
    """Wait until the bag holds STARTED_BYTES, that is until chunks of steps are on disk."""
    deadline = time.monotonic() + START_TIMEOUT
    while sum(f.stat().st_size for f in bag.glob('*.mcap')) < STARTED_BYTES:
        assert time.monotonic() < deadline and not processes.poll(), (
            f'no {STARTED_BYTES} bytes of bag after {START_TIMEOUT:g} s\n{processes.report()}')
        time.sleep(0.1)


def test_killed_controller_is_reported_and_the_bag_survives(tmp_path):
    """
    The plant and the recorder end with status 1 once peer_timeout passed without a message.

    The reference and the filter do too, but only after they gave up waiting for the dead
    controller to acknowledge their last messages (GraphNode.flush_publishers), so they are
    not waited for. peer_timeout is waited out here, so it is short, and the plant starts last.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(0), 10.0, plant_last=True) as processes:
        wait_until_under_way(processes, bag)
        processes['controller'].send_signal(signal.SIGKILL)
        statuses = processes.wait(['plant', 'recorder'], what='after the controller was killed')
        plant, report = processes.stderr('plant'), processes.report()
    assert statuses == {'plant': 1, 'recorder': 1}, report
    assert 'plant: waited' in plant and 'effort_controller/commands (controller)' in plant, plant
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    assert np.all(np.isfinite(recorded['q']))


def assert_whole_steps(bag, report):
    """
    Assert that every topic of the bag holds as many messages, but for the reference's.

    The reference's may hold one more: the next step's, sent ahead (nodes/reference.py). A
    topic behind the others names what the recorder did not get before it closed its bag.
    """
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    ahead = counts.pop('/' + topics.DESIRED_JOINT_STATES.name)
    most = max(counts.values())
    behind = {name: most - count for name, count in counts.items() if count < most}
    assert not behind and most > 100, (
        f'the recorder closed the bag with {most} messages on the topics but {behind} fewer on '
        f'these\n{report}')
    assert ahead - most in (0, 1), f'{ahead} desired_joint_states for {most} steps\n{report}'


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGHUP])
def test_ctrl_c_ends_every_node_cleanly_and_the_bag_is_complete(tmp_path, signum):
    """
    Ctrl-C in a terminal running the graph, or the terminal closed: the signal to every node.

    Each exits 0 (it notes the signal, the plant publishes no further step), and the recorder
    drains what is in flight, so its bag holds whole steps and is closed with its summary.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(1), PEER_TIMEOUT) as processes:
        wait_until_under_way(processes, bag)
        interrupted = time.monotonic() - processes.started
        for node in NODES:
            processes[node].send_signal(signum)
        statuses = processes.wait(what=f'after {signum.name}')
        report = f'{signum.name} at {interrupted:.1f} s\n{processes.report()}'
    assert statuses == dict.fromkeys(NODES, 0), report
    assert_whole_steps(bag, report)
    info = run_info(bag)
    assert info['interrupted'] == signum.name, report
    # one wall time: the recorder's end line and run_info.yaml, from its first step to the signal
    (end,) = lines_with(processes.stderr('recorder'), f'interrupted by {signum.name}: steps ')
    assert f"wall time {info['wall_time_s']:.3f} s" in end, (end, info)


def test_ctrl_c_in_a_terminal_under_ros2_launch_is_one_stop(tmp_path):
    """
    Ctrl-C in the terminal of `ros2 launch`: SIGINT to each node's process group, then launch's.

    The second SIGINT comes within SAME_STOP of the first, so it is the same Ctrl-C: every node
    finishes as after one signal (exit 0, INFO lines, no ERROR), and the bag holds whole steps.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(4), PEER_TIMEOUT) as processes:
        wait_until_under_way(processes, bag)
        terminal = time.monotonic()
        for node in NODES:  # the terminal signals the foreground process group
            os.killpg(processes[node].pid, signal.SIGINT)
        time.sleep(LAUNCH_DELAY)
        for node in NODES:  # launch forwards SIGINT to each process it started
            processes[node].send_signal(signal.SIGINT)
        gap = time.monotonic() - terminal
        statuses = processes.wait(what='after the two SIGINTs')
        report = f'the SIGINTs {gap:.2f} s apart\n{processes.report()}'
    assert gap < SAME_STOP, report  # else the test, not the product, was too slow
    assert statuses == dict.fromkeys(NODES, 0), report
    for node in NODES:
        err = processes.stderr(node)
        assert '[ERROR]' not in err and 'second signal' not in err, report
        assert len(lines_with(err, '[INFO]', 'interrupted by SIGINT: steps ')) == 1, report
    assert_whole_steps(bag, report)


def lines_with(text, *words):
    return [line for line in text.splitlines() if all(word in line for word in words)]


def test_ctrl_c_while_a_node_is_stalled_still_ends_the_bag_on_a_whole_step(tmp_path):
    """
    Ctrl-C while the controller does not run for a second, as a loaded machine may do.

    The controller is stopped (SIGSTOP) before the signals and continued a second later, so
    the step in flight completes only then: the recorder waits for it, and the other nodes go on
    answering until it has left (GraphNode.incomplete). The same wait covers a sample the
    recorder's reader lost in a full transport buffer: reliable delivery repairs it only after
    Fast DDS's next heartbeat, up to 3 s later, and only while its writer is still there.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(2), PEER_TIMEOUT) as processes:
        wait_until_under_way(processes, bag)
        processes['controller'].send_signal(signal.SIGSTOP)
        for node in NODES:
            processes[node].send_signal(signal.SIGINT)
        time.sleep(1.0)
        processes['controller'].send_signal(signal.SIGCONT)
        statuses = processes.wait(what='after SIGINT')
        report = processes.report()
    assert statuses == dict.fromkeys(NODES, 0), report
    assert_whole_steps(bag, report)
    assert 'incomplete step' not in processes.stderr('recorder'), report


def test_a_second_ctrl_c_ends_the_wait_for_a_stalled_node(tmp_path):
    """
    A second Ctrl-C while the recorder waits for the step of a stopped controller.

    It comes SAME_STOP after the first, so it is a second stop. Every node still running then
    exits 0, each saying that the second signal ended its wait (not the wait's cap,
    COMPLETE_STEP_WAIT after the first), and the recorder's bag ends on the step it got in
    part, which one warning line names with what it lacks, as the bag's counts show.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(3), PEER_TIMEOUT) as processes:
        wait_until_under_way(processes, bag)
        processes['controller'].send_signal(signal.SIGSTOP)
        time.sleep(0.3)  # the plant's next step is out, and the controller cannot answer it
        for node in NODES:
            processes[node].send_signal(signal.SIGINT)
        first = time.monotonic()
        time.sleep(SAME_STOP + 0.2)
        for node in NODES:  # the stopped controller gets them once it continues
            processes[node].send_signal(signal.SIGINT)
        again = time.monotonic() - first
        running = [node for node in NODES if node != 'controller']
        statuses = processes.wait(running, what='after a second SIGINT')
        processes['controller'].send_signal(signal.SIGCONT)
        statuses.update(processes.wait(['controller'], what='after SIGCONT'))
        report = f'second SIGINT {again:.1f} s after the first\n{processes.report()}'
        recorder = processes.stderr('recorder')
    assert statuses == dict.fromkeys(NODES, 0), report
    for node in running:
        assert lines_with(processes.stderr(node), '[INFO]', 'a second signal (SIGINT'), report
    notes = [line for line in recorder.splitlines() if 'incomplete step' in line]
    assert len(notes) == 1, report
    assert_note_matches_the_bag(notes[0], bag, report)


def assert_note_matches_the_bag(note, bag, report):
    """
    Assert that the recorder's note names the topics the bag's counts show behind, and by how much.

    'the bag ends on N incomplete step(s): nothing came on step K on /a (node), ...' (or 'from
    step K' when the later steps lack it too): a topic named under step K holds K messages,
    every other the bag's K0 + N, where K0 is the first step named; the reference's may hold
    one more (assert_whole_steps).
    """
    found = re.search(r'the bag ends on (\d+) incomplete steps?: nothing came (.*)$', note)
    assert found, note
    lacking = {name: int(step)
               for step, names in re.findall(r'(?:on|from) step (\d+) on ([^;]*)', found[2])
               for name in re.findall(r'(/\S+) \(', names)}
    assert lacking, note
    steps = min(lacking.values()) + int(found[1])
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    expected = {name: lacking.get(name, steps) for name in counts}
    ahead = '/' + topics.DESIRED_JOINT_STATES.name
    if ahead not in lacking and counts[ahead] == steps + 1:
        expected[ahead] = steps + 1  # the next step's, sent ahead
    assert counts == expected, f'{note}\n{counts}\n{report}'


def test_the_recorder_counts_the_steps_it_got_in_part(tmp_path, config_path, capfd):
    """
    The count that the recorder's wait after a signal and its note at the end both read.

    The reference's message sent a step ahead makes no step part-received on its own; a step
    with some of its topics is one, and the note, one warning line when the bag closes, names
    the topics it lacks from which step, as the bag's counts show.
    """
    bag = tmp_path / 'bag'
    overrides = {'duration': 0.01, 'recorder.output': str(bag), 'recorder.overwrite': True}
    answers = [f'/{t.name}' for t in topics.TOPICS[3:]]  # what the controller's answer brings
    named = ('/command_filter/input (controller), /command_filter/output (command_filter), '
             '/command_filter/state (command_filter), /effort_controller/commands (controller), '
             '/controller/parameter_estimates (controller), /controller/state (controller)')
    two_steps = ('the bag ends on 2 incomplete steps: nothing came from step 1 on '
                 f'{named}; on step 2 on /clock (plant)')
    with graph_context(ros_arguments(config_path('example1_proposed'), overrides)) as context:
        recorder = RecorderNode(context=context, subscribe=False)
        try:
            def take(*sent):
                for topic in sent:
                    recorder.intake[topic](b'\0\1\0\0')

            take(*topics.TOPICS)
            take(topics.DESIRED_JOINT_STATES)  # step 1's, sent ahead
            assert recorder._queued_steps() == (1, 0, {})
            assert not recorder.incomplete() and recorder.incomplete_note() == ''
            take(topics.CLOCK, topics.JOINT_STATES)
            assert recorder._queued_steps() == (1, 1, dict.fromkeys(answers, 1))
            assert recorder.incomplete()
            assert recorder.incomplete_note() == (
                f'the bag ends on 1 incomplete step: nothing came on step 1 on {named}')
            take(topics.JOINT_STATES, topics.DESIRED_JOINT_STATES)  # step 2, its clock lost
            assert recorder._queued_steps() == (1, 2, {**dict.fromkeys(answers, 1), '/clock': 2})
            assert recorder.incomplete_note() == two_steps
            recorder.finish()
        finally:
            recorder.destroy_node()  # finishes again: nothing more to say
    notes = [line for line in capfd.readouterr().err.splitlines() if 'incomplete step' in line]
    assert len(notes) == 1 and notes[0].endswith(two_steps), notes
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    assert counts == {'/clock': 2, '/joint_states': 3, '/desired_joint_states': 3,
                      **dict.fromkeys(answers, 1)}
    assert_note_matches_the_bag(two_steps, bag, '')


HANGING_TEARDOWN = """
import ctypes
import sys
from arm_ftc.nodes import common
from arm_ftc.nodes.plant import PlantNode


class HangingPlant(PlantNode):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.done = ENDS  # a run that ends well at once (status 0), else a fault on its peers

    def destroy_node(self):
        print('TEARDOWN', flush=True)
        ctypes.PyDLL(None).sleep(600)  # in C, holding the GIL, as rcl node fini did


common.TEARDOWN_LIMIT = 1.0
sys.exit(common.run_node(HangingPlant))
"""


@pytest.mark.parametrize('ends, status', [(False, 1), (True, 0)])
def test_a_node_whose_teardown_hangs_exits_with_its_status_and_says_where(
        tmp_path, ends, status):
    """
    A plant whose destroy_node never returns, alone: a fault (no peers) or a run that ended.

    Its teardown hangs inside a C call that holds the GIL, where no Python code runs again; the
    process still exits with the run's status after TEARDOWN_LIMIT (1 s here), once the stack
    of the hung thread is on stderr.
    """
    done = subprocess.run(
        [sys.executable, '-c', HANGING_TEARDOWN.replace('ENDS', str(ends)), '--ros-args',
         '--params-file', str(CONFIG / 'example1_proposed.yaml'), '-p', 'startup_timeout:=0.5'],
        env=subprocess_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'), cwd=tmp_path,
        capture_output=True, text=True, timeout=60)
    assert done.returncode == status and done.stdout == 'TEARDOWN\n', done
    dump = done.stderr[done.stderr.index('Timeout (0:00:01)!'):]  # the watchdog ended it
    assert 'in destroy_node' in dump and 'Traceback' not in done.stderr, done.stderr

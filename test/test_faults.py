"""
Each node in its own process: a peer that dies, Ctrl-C, a closed terminal, a hung teardown.

The survivors of a killed peer name what they wait for and exit non-zero instead of hanging; on
Ctrl-C (SIGINT) or a closed terminal (SIGHUP) every node exits 0, once the recorder has the step
under way whole, even from a node the machine delays; the SIGINT of a terminal and the one ros2
launch forwards are one Ctrl-C, and a later second Ctrl-C ends that wait at once. Either way the
recorder's bag keeps the steps made, and a bag that ends on a step received in part says so in
one line (the recorder's count of such steps is also tested on its own). A node whose teardown
hangs after its run still exits with the run's status, and says where it hung. Under
use_sim_time the watchdogs keep to wall time once /clock stops, and the steps recorded are the
ROS-free closed loop's, bit for bit.

Each graph's run is under way once the recorder has handed its first batch of steps to its
writer process (its DEBUG line; some hundred steps): the signals come then.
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
from arm_ftc.blocks import simulate
from arm_ftc.nodes.recorder import RecorderNode
from arm_ftc.nodes.spinning import SAME_STOP
from arm_ftc.parameters import load_config
from arm_ftc.runner import graph_context, ros_arguments
from conftest import CONFIG, ros_domain_id, start_in_stages, subprocess_env
import numpy as np

PARAMS = str(CONFIG / 'example1_proposed.yaml')
NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')
START_TIMEOUT = 120.0  # s for five processes to start and find each other, however loaded
# A running graph on a loaded machine may stall for seconds: PEER_TIMEOUT where no test waits it
# out. Where one does, the default, longer than the 3 s in which Fast DDS repairs a lost sample.
PEER_TIMEOUT = 30.0
DEFAULT_PEER_TIMEOUT = 5.0
LAUNCH_DELAY = 0.2  # s from the terminal's SIGINT to the one ros2 launch forwards (< SAME_STOP)
STALL = 1.0  # s that a stopped controller holds up the step in flight (> DRAIN_AFTER_SIGNAL)
UNDER_WAY = 'handed to the writer process'  # the recorder's DEBUG line of each batch of steps


def node_command(node, bag, peer_timeout, *parameters):
    command = [sys.executable, '-m', f'arm_ftc.nodes.{node}', '--ros-args',
               '--params-file', PARAMS, '-p', 'duration:=600.0',
               '-p', f'peer_timeout:={peer_timeout}', '-p', 'wait_for_recorder:=true',
               '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true']
    for parameter in parameters:
        command += ['-p', parameter]
    if node == 'recorder':
        command += ['--log-level', 'recorder:=debug']  # UNDER_WAY
    return command


def start_graph(bag, folder, domain_id, peer_timeout=PEER_TIMEOUT, parameters=()):
    """
    Start the five nodes, each in its own process, the plant first (conftest.start_in_stages).

    With a peer_timeout shorter than PEER_TIMEOUT the plant starts last instead, after the
    others, so that they match one another before step 0 however loaded the machine.
    """
    env = subprocess_env(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    first = ('plant',) if peer_timeout >= PEER_TIMEOUT else NODES[:-1]
    return start_in_stages({n: node_command(n, bag, peer_timeout, *parameters) for n in NODES},
                           env, folder, first, START_TIMEOUT)


def wait_until_under_way(processes):
    """Wait until the recorder handed a batch of steps to its writer: some hundred steps in."""
    processes.wait_for_line('recorder', UNDER_WAY, START_TIMEOUT)


def test_killed_controller_is_reported_and_the_bag_survives(tmp_path):
    """
    The plant and the recorder end with status 1 once peer_timeout passed without a message.

    The reference and the filter do too, but only after they gave up waiting for the dead
    controller to acknowledge their last messages (GraphNode.flush_publishers), so they are
    not waited for. peer_timeout is waited out here: the default (DEFAULT_PEER_TIMEOUT).

    Every node runs with use_sim_time:=true: they start (their waits are on the steady clock),
    their ROS clocks follow /clock, the watchdogs still fire once /clock stopped with the
    controller, and the steps recorded are the ROS-free closed loop's, bit for bit (sim time
    changes nothing: in one process, test_graph_runtime compares whole bags).
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(0), DEFAULT_PEER_TIMEOUT,
                     ['use_sim_time:=true']) as processes:
        wait_until_under_way(processes)
        processes['controller'].send_signal(signal.SIGKILL)
        statuses = processes.wait(['plant', 'recorder'], what='after the controller was killed')
        plant, report = processes.stderr('plant'), processes.report()
    assert statuses == {'plant': 1, 'recorder': 1}, report
    assert 'plant: waited' in plant and 'effort_controller/commands (controller)' in plant, plant
    for node in ('plant', 'recorder'):
        (end,) = lines_with(processes.stderr(node), '[INFO]', 'fault: steps ')
        sim = float(end.split('sim time ')[1].split(' s')[0])
        clock = float(end.split('ROS clock ')[1].split(' s (use_sim_time)')[0])
        assert 0 < clock <= sim, end  # the stamp of a step it heard: t_k = k h, k < its steps
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    oracle = simulate(load_config(PARAMS), steps=len(recorded.t))
    for name in ('q', 'qd', 'xd', 'tau', 'theta_hat', 'x2c', 'xi1'):
        np.testing.assert_array_equal(recorded[name], oracle[name], err_msg=name)


def test_a_peer_that_refuses_step_0_ends_the_recorder_and_the_bag_reads(tmp_path):
    """
    The controller, started by hand with Example 2's file, refuses Example 1's step 0.

    It stops on that message (another arm's joints), so step 0 never comes whole: the recorder,
    which got the plant's part of it, stops peer_timeout later, naming the topics step 0 lacks
    and their publishers, as the plant does for its command; its bag holds what came, on a
    step it says is incomplete. The plant and the reference stop after peer_timeout too, and
    the command filter, which never got its first input, once the plant has left. No
    startup_timeout: by hand, the nodes wait for their first peers without a deadline, but not
    once the run has begun.
    """
    bag = tmp_path / 'bag'
    env = subprocess_env(ROS_DOMAIN_ID=str(ros_domain_id(0)),
                         ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    commands = {n: node_command(n, bag, DEFAULT_PEER_TIMEOUT) for n in NODES}
    commands['controller'][commands['controller'].index(PARAMS)] = str(
        CONFIG / 'example2_proposed.yaml')
    # the filter sends nothing in this run, so nothing of it waits for readers: a short
    # peer_timeout only ends its wait for a plant sooner
    commands['command_filter'] = node_command('command_filter', bag, 1.0)
    with start_in_stages(commands, env, tmp_path, NODES[:-1], START_TIMEOUT) as processes:
        statuses = processes.wait(timeout=START_TIMEOUT,
                                  what='after the controller refused step 0')
        recorder, report = processes.stderr('recorder'), processes.report()
    assert statuses == dict.fromkeys(NODES, 1), report
    assert 'controller: rejected message in lockstep: ' in processes.stderr('controller'), report
    # its input never came: it stops once the plant has left
    assert 'command_filter: the plant left the graph before /command_filter/input (controller) ' \
        'came' in processes.stderr('command_filter'), report
    (fault,) = lines_with(recorder, '[ERROR]', 'recorder: waited ')
    # the reference's part of step 0 is lost too when the controller left before it matched
    assert re.search(r'recorder: waited [0-9.]+ s for step 0 on (/desired_joint_states '
                     r'\(reference\), )?/command_filter/input \(controller\), .*'
                     r'/controller/state \(controller\) \(peer_timeout 5 s\)$', fault), fault
    assert 'the bag ends on 1 incomplete step: nothing came on step 0 on ' in recorder, report
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    assert (counts['/clock'], counts['/joint_states']) == (1, 1), counts
    assert run_info(bag)['fault'] == fault.split(']: ', 1)[1], run_info(bag)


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


def test_ctrl_c_under_ros2_launch_is_one_stop_that_waits_for_a_stalled_node(tmp_path):
    """
    Ctrl-C in a terminal while the controller does not run for a second, as a loaded machine may.

    The terminal sends SIGINT to each node's process group, and `ros2 launch` forwards one to each
    node within SAME_STOP, so it is the same Ctrl-C: every node exits 0 as after one signal (it
    notes the signal, the plant publishes no further step; INFO lines, no ERROR), and the
    recorder's bag holds whole steps, is closed with its summary, and its end line and
    run_info.yaml give one wall time.

    The controller is stopped (SIGSTOP) before the signals and continued a second later, so the
    step in flight completes only then: the recorder waits for it (a second stop would end that
    wait: launch's SIGINT is not one), and the other nodes go on answering until it has left
    (GraphNode.incomplete). The same wait covers a sample the recorder's reader lost in a full
    transport buffer: reliable delivery repairs it only after Fast DDS's next heartbeat, up to
    3 s later, and only while its writer is still there.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(4)) as processes:
        wait_until_under_way(processes)
        processes['controller'].send_signal(signal.SIGSTOP)
        terminal = time.monotonic()
        for node in NODES:  # the terminal signals the foreground process group
            os.killpg(processes[node].pid, signal.SIGINT)
        time.sleep(LAUNCH_DELAY)
        for node in NODES:  # launch forwards SIGINT to each process it started
            processes[node].send_signal(signal.SIGINT)
        gap = time.monotonic() - terminal
        time.sleep(STALL - LAUNCH_DELAY)
        processes['controller'].send_signal(signal.SIGCONT)
        statuses = processes.wait(what='after the two SIGINTs')
        report = f'the SIGINTs {gap:.2f} s apart\n{processes.report()}'
    assert gap < SAME_STOP, report  # else the test, not the product, was too slow
    assert statuses == dict.fromkeys(NODES, 0), report
    for node in NODES:
        err = processes.stderr(node)
        assert '[ERROR]' not in err and 'second signal' not in err, report
        assert len(lines_with(err, '[INFO]', 'interrupted by SIGINT: steps ')) == 1, report
    assert_whole_steps(bag, report)
    recorder = processes.stderr('recorder')
    assert 'incomplete step' not in recorder, report
    assert_one_wall_time(bag, recorder, 'SIGINT', report)


def assert_one_wall_time(bag, recorder, signal_name, report):
    """Assert that run_info.yaml and the recorder's end line name the signal and one wall time."""
    info = run_info(bag)
    assert info['interrupted'] == signal_name, report
    # one wall time: the recorder's end line and run_info.yaml, from its first step to the signal
    (end,) = lines_with(recorder, f'interrupted by {signal_name}: steps ')
    assert f"wall time {info['wall_time_s']:.3f} s" in end, (end, info)


def lines_with(text, *words):
    return [line for line in text.splitlines() if all(word in line for word in words)]


def test_closing_the_terminal_after_ctrl_c_ends_the_wait_for_a_stalled_node(tmp_path):
    """
    The terminal closed (SIGHUP) while the recorder waits, after Ctrl-C, for a stopped node.

    SIGHUP stops a node as SIGINT does; to each process group, it reaches the recorder's writer
    process too, which leaves ending the bag to the recorder. It comes SAME_STOP after the
    Ctrl-C, so it is a second stop. Every node still running then exits 0; the recorder says
    that the second signal ended its wait (not the wait's cap, COMPLETE_STEP_WAIT after the
    first), and its bag ends on the step it got in part, which one warning line names with what
    it lacks, as the bag's counts show.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(3)) as processes:
        wait_until_under_way(processes)
        processes['controller'].send_signal(signal.SIGSTOP)
        time.sleep(0.3)  # the plant's next step is out, and the controller cannot answer it
        for node in NODES:  # Ctrl-C: the terminal signals each foreground process group
            os.killpg(processes[node].pid, signal.SIGINT)
        first = time.monotonic()
        time.sleep(SAME_STOP + 0.2)
        for node in NODES:  # the stopped controller gets it once it continues
            os.killpg(processes[node].pid, signal.SIGHUP)
        again = time.monotonic() - first
        running = [node for node in NODES if node != 'controller']
        statuses = processes.wait(running, what='after SIGHUP')
        processes['controller'].send_signal(signal.SIGCONT)
        statuses.update(processes.wait(['controller'], what='after SIGCONT'))
        report = f'SIGHUP {again:.1f} s after SIGINT\n{processes.report()}'
        recorder = processes.stderr('recorder')
    assert statuses == dict.fromkeys(NODES, 0), report
    # The recorder lacks the stopped controller's messages of the step under way, so it is
    # still waiting when SIGHUP comes. The others wait only while a message of theirs is
    # unacknowledged; one whose wait was over, and that is still shutting down on a loaded
    # machine, takes SIGHUP as nothing more to end.
    assert lines_with(recorder, '[INFO]', 'a second signal (SIGHUP'), report
    for node in running:
        err = processes.stderr(node)
        assert '[ERROR]' not in err, report
        assert len(lines_with(err, '[INFO]', 'interrupted by SIG')) == 1, report
    notes = [line for line in recorder.splitlines() if 'incomplete step' in line]
    assert len(notes) == 1, report
    assert_note_matches_the_bag(notes[0], bag, report)
    assert run_info(bag)['interrupted'] == 'SIGINT', report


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


def test_a_node_whose_teardown_hangs_exits_with_its_status_and_says_where(tmp_path):
    """
    A plant whose destroy_node never returns, alone: a fault (no peers), and a run that ended.

    Its teardown hangs inside a C call that holds the GIL, where no Python code runs again; the
    process still exits with the run's status after TEARDOWN_LIMIT (1 s here), once the stack
    of the hung thread is on stderr. The two plants run at once, each isolated.
    """
    processes = {}
    try:
        for ends, status in ((False, 1), (True, 0)):
            processes[status] = subprocess.Popen(
                [sys.executable, '-c', HANGING_TEARDOWN.replace('ENDS', str(ends)), '--ros-args',
                 '--params-file', str(CONFIG / 'example1_proposed.yaml'),
                 '-p', 'startup_timeout:=0.5'],
                env=subprocess_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'), cwd=tmp_path,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ended = {status: process.communicate(timeout=60)
                 for status, process in processes.items()}
    finally:
        for process in processes.values():
            process.kill()
            process.wait()
    for status, (out, err) in ended.items():
        done = (status, processes[status].returncode, out, err)
        assert processes[status].returncode == status and out == 'TEARDOWN\n', done
        dump = err[err.index('Timeout (0:00:01)!'):]  # the watchdog ended it
        assert 'in destroy_node' in dump and 'Traceback' not in err, done

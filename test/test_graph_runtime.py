"""
The graph at run time, as `ros2 run` starts it: sim time, free-running, logs, signals.

Each multi-process test starts the real executables, one process each, the way their installed
console scripts do (`from arm_ftc.entry import <name>`), over DDS on a ROS domain of its own
(localhost discovery), in stages (conftest.start_in_stages). The timeouts are generous
and name what they waited for; no test bounds an elapsed time: how soon a signal ends a stuck
run is the decision of spinning.Stopping, tested on a clock of its own, and a process that
hangs forever is what the others prove not to.
"""
import io
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run, run_info
from arm_ftc.bag.reader import bag_topics
from arm_ftc.blocks import simulate
from arm_ftc.nodes.spinning import COMPLETE_STEP_WAIT, SAME_STOP, STOP_BUDGET, Stopping
from arm_ftc.parameters import load_config
from arm_ftc.runner import run_graph
from conftest import CONFIG, ros_domain_id, start_in_stages, subprocess_env
import numpy as np
import pytest
import yaml

PARAMS = str(CONFIG / 'example1_proposed.yaml')
NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')
RUN_TIMEOUT = 120.0  # s for a short multi-process run, start-up included, on a loaded machine
# `arm-ftc`, as its console script runs it
ARM_FTC = [sys.executable, '-c',
           'import sys; from arm_ftc.entry import arm_ftc; sys.exit(arm_ftc())']


def node_command(name, *ros_args):
    """Return the command line of executable `name`, as its console script runs it."""
    return [sys.executable, '-c',
            f'import sys; from arm_ftc.entry import {name}; sys.exit({name}())',
            '--ros-args', '--params-file', PARAMS, *ros_args]


def results_of(processes, what, timeout=RUN_TIMEOUT):
    """Wait for every NodeProcesses process; return {name: (exit status, stderr)}."""
    statuses = processes.wait(timeout=timeout, what=what)
    return {name: (status, processes.stderr(name)) for name, status in statuses.items()}


def report(results):
    return '\n'.join(f'--- {name}: exit {status}\n{stderr[-1500:]}'
                     for name, (status, stderr) in results.items())


def lines_with(text, word):
    return [line for line in text.splitlines() if word in line]


def graph(bag, *parameters):
    """
    Return the five nodes' commands, recording into `bag`, with `parameters` on top.

    peer_timeout is long: no test waits it out, and a node's first message waits up to
    peer_timeout for its readers to match, which takes seconds on a loaded machine.
    """
    common = ['-p', 'wait_for_recorder:=true', '-p', 'peer_timeout:=30.0']
    for parameter in parameters:
        common += ['-p', parameter]
    commands = {name: node_command(name, *common) for name in NODES}
    # its DEBUG line of each batch handed to its writer (some hundred steps) shows a run under way
    commands['recorder'] += ['-p', f'recorder.output:={bag}', '--log-level', 'recorder:=debug']
    return commands


UNDER_WAY = 'handed to the writer process'  # the recorder's DEBUG line of a batch of steps


def dds_env(offset):
    """Return a child environment on this worker's ROS domain `offset`, localhost discovery."""
    return subprocess_env(ROS_DOMAIN_ID=str(ros_domain_id(offset)),
                          ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


# -- sim time -------------------------------------------------------------------------------------

def test_sim_time_changes_nothing_and_the_clocks_follow_the_plant(tmp_path):
    """
    Run the graph with use_sim_time:=true: the same bag as without, byte for byte.

    Every node's ROS clock follows /clock (the in-process bus hands it to the nodes' ROS
    clocks; over DDS, in a process each, test_faults' killed-controller graph runs with sim
    time: there the recorded steps are the closed loop's, bit for bit).
    """
    bag, without = tmp_path / 'bag', tmp_path / 'without' / 'bag'
    result = run_graph(PARAMS, {'duration': 0.2, 'use_sim_time': True}, output=bag)
    assert not result.fault and result.steps == 200
    for name, node in result.nodes.items():
        assert node.get_clock().now().nanoseconds == 199_000_000, name
    run_graph(PARAMS, {'duration': 0.2}, output=without)
    for name in ('bag_0.mcap', 'metadata.yaml'):
        assert (bag / name).read_bytes() == (without / name).read_bytes(), name
    assert run_info(bag)['use_sim_time'] is True and run_info(without)['use_sim_time'] is False


# -- free-running ---------------------------------------------------------------------------------

# A free-running plant steps on its clock from step 0, whoever is still starting: it starts last,
# once the others wait for it (conftest.start_in_stages).
FREE_RUNNING_FIRST = NODES[:-1]


def test_free_running_processes_end_and_report(tmp_path):
    """
    End free-running processes after the plant's last step, and report.

    Every node ends once the plant published its last step; the end reports the real-time factor
    against the one asked and the steps each node skipped.
    """
    bag = tmp_path / 'bag'
    commands = graph(bag, 'duration:=0.5', 'lockstep:=false', 'real_time_factor:=0.25')
    with start_in_stages(commands, dds_env(1), tmp_path, FREE_RUNNING_FIRST) as processes:
        results = results_of(processes,
                             'the end of a free-running run of 500 steps at real_time_factor 0.25')
    assert {name: status for name, (status, _) in results.items()} == dict.fromkeys(NODES, 0), \
        report(results)
    for name, (_, stderr) in results.items():
        assert len(lines_with(stderr, 'waiting for')) == 1, stderr
        (end,) = lines_with(stderr, 'finished: steps ')
        assert 'real-time factor ' in end and '(asked 0.25)' in end, end
        assert 'Traceback' not in stderr
    assert 'skipped steps ' in lines_with(results['controller'][1], 'finished:')[0]
    info = run_info(bag)
    assert info['lockstep'] is False and info['real_time_factor_asked'] == 0.25
    assert info['steps'] == 500 and 0 < info['real_time_factor'] <= 0.3, info
    assert set(info['skipped_steps']) == {'reference', 'controller', 'command_filter'}
    assert 0 <= info['skipped_steps']['controller'] < 500
    assert bag_topics(bag)['/clock']['message_count'] == 500


def test_free_running_nodes_end_when_the_plant_leaves(tmp_path):
    """
    End the free-running nodes when the plant leaves the graph.

    The plant is stopped mid-run (Ctrl-C to it alone, once the recorder has some hundred steps);
    the others, which never see the last step, end too. use_sim_time:=true on all: their
    watchdogs keep to wall time, and their ROS clocks followed /clock.
    """
    bag = tmp_path / 'bag'
    commands = graph(bag, 'duration:=600.0', 'lockstep:=false', 'real_time_factor:=0.25',
                     'use_sim_time:=true')
    with start_in_stages(commands, dds_env(2), tmp_path, FREE_RUNNING_FIRST) as processes:
        processes.wait_for_line('recorder', UNDER_WAY, RUN_TIMEOUT)
        processes['plant'].send_signal(signal.SIGINT)
        results = results_of(processes, 'the nodes to notice that the plant left the graph')
    assert {name: status for name, (status, _) in results.items()} == dict.fromkeys(NODES, 0), \
        report(results)
    (stopped,) = lines_with(results['plant'][1], 'interrupted by SIGINT: steps ')
    for name in NODES[:-1]:
        assert lines_with(results[name][1], 'the plant left the graph'), results[name][1]
        assert lines_with(results[name][1], 'finished: steps '), results[name][1]
    made = float(stopped.split('sim time ')[1].split(' s')[0])  # the last /clock: t_k = k h
    for name, (_, stderr) in results.items():
        (end,) = lines_with(stderr, 'ROS clock ')
        clock = float(end.split('ROS clock ')[1].split(' s (use_sim_time)')[0])
        assert 0 < clock <= made, (end, stopped)
    assert run_info(bag)['steps'] > 0


def test_free_running_peer_timeout_on_the_steady_clock(tmp_path):
    """
    Stop free-running nodes by peer_timeout, under use_sim_time, in one process.

    With no plant the ROS clock stands still, yet each node stops after twice peer_timeout of
    wall time and names the input it waited for (the watchdog of a node in a process of its own).
    """
    result = run_graph(PARAMS, {'lockstep': False, 'use_sim_time': True, 'peer_timeout': 0.3},
                       output=tmp_path / 'bag', leave_out=('plant',))
    assert ': waited ' in result.fault, result.summary()
    for name, node in result.nodes.items():
        if node.fault:  # each gave twice peer_timeout of wall time, though its ROS clock is at 0
            assert node.fault.startswith(f'{name}: waited '), node.fault
            assert float(node.fault.split('waited ')[1].split(' s')[0]) >= 2 * 0.3, node.fault
        assert node.get_clock().now().nanoseconds == 0, name


# -- logs -----------------------------------------------------------------------------------------

def test_node_logs_start_progress_and_end(capfd):
    from arm_ftc.nodes.plant import PlantNode
    import rclpy
    context = rclpy.Context()
    rclpy.init(args=['plant', '--ros-args', '--params-file', PARAMS, '-p', 'duration:=2.0'],
               context=context)
    try:
        node = PlantNode(context=context)
        assert node.start_line([PARAMS]) == (
            "waiting for every topic's publisher and subscribers (the graph's nodes); "
            f'parameter file {PARAMS}; 2000 steps of 0.001 s, lockstep')
        node.step_index, node.started_at, node.ended_at = 500, 10.0, 12.0  # 2 s of wall time
        node.log_progress()
        assert node.end_line() == ('finished: steps 500 of 2000, sim time 0.500 s, wall time '
                                   '2.000 s, real-time factor 0.25')
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert 'step 500 of 2000 (25 %), real-time factor 0.25' in capfd.readouterr().err


# -- waiting for peers ----------------------------------------------------------------------------

def isolated_node(node_class, *ros_args):
    """Yield a node of `node_class` alone in a context of its own (discovery off)."""
    from arm_ftc.runner import graph_context
    with graph_context(['--params-file', PARAMS, *ros_args]) as context:
        node = node_class(context=context)
        try:
            yield node
        finally:
            node.destroy_node()


def test_before_the_first_step_the_plant_waits_without_a_deadline(capfd):
    """
    Started by hand, the plant waits for its peers as long as it takes and says whom it lacks.

    Every WAIT_LOG_PERIOD it names each topic's missing publisher or subscribers, by the name
    the topic has after the namespace and remaps.
    """
    from arm_ftc.nodes.common import WAIT_LOG_PERIOD
    from arm_ftc.nodes.plant import PlantNode
    for node in isolated_node(PlantNode, '-r', '__ns:=/arm1', '-r', 'joint_states:=js'):
        for waited in (1.0, WAIT_LOG_PERIOD + 0.1, WAIT_LOG_PERIOD + 1.0, 1e6):
            node._gather_peers(waited)
        assert not node.done and node.fault is None
    lines = lines_with(capfd.readouterr().err, 'the graph still lacks')
    assert len(lines) == 2, lines  # at WAIT_LOG_PERIOD, then 1e6 s: every period, not every check
    assert lines[0].split('[arm1.plant]: ')[1].startswith(
        'after 5 s the graph still lacks /arm1/clock (subscriber reference missing, 0 of 1); '
        '/arm1/js (subscriber controller missing, 0 of 1); /arm1/desired_joint_states '
        '(publisher reference missing; subscriber controller missing, 0 of 1);'), lines[0]
    assert lines[0].endswith('waiting without a deadline before the first step '
                             '(startup_timeout sets one)'), lines[0]


def test_startup_timeout_is_a_deadline_for_the_first_peers(capfd):
    """With startup_timeout the plant stops once it passed, naming it and what is missing."""
    from arm_ftc.nodes.plant import PlantNode
    for node in isolated_node(PlantNode, '-p', 'startup_timeout:=2.0', '-p', 'peer_timeout:=1.0'):
        node._gather_peers(1.9)
        assert node.fault is None
        node._gather_peers(2.1)
        assert node.fault.startswith('plant: after 2.1 s (startup_timeout 2 s) the graph still '
                                     'lacks /clock (subscriber reference missing, 0 of 1); '), \
            node.fault


@pytest.mark.parametrize('startup, waited, fault', [
    (0.0, 1e6, None),  # started by hand: no deadline before the first step
    (2.0, 2.9, None),
    (2.0, 3.1, 'controller: waited W s for /arm1/js (plant) and /arm1/desired_joint_states '
               '(reference) before the first step (startup_timeout 2 s + peer_timeout 1 s)')])
def test_the_other_nodes_wait_for_their_first_input_as_long(startup, waited, fault):
    """Before its first input a node waits startup_timeout and then peer_timeout, or for ever."""
    from arm_ftc.nodes.controller import ControllerNode
    for node in isolated_node(ControllerNode, '-r', '__ns:=/arm1', '-r', 'joint_states:=js',
                              '-p', f'startup_timeout:={startup}', '-p', 'peer_timeout:=1.0'):
        node._since = time.monotonic() - waited
        node._check_waiting()
        assert node.fault == fault or re.sub(r'waited [0-9.]+ s', 'waited W s',
                                             node.fault) == fault, node.fault


def test_once_the_run_has_started_peer_timeout_applies():
    """After the first input a node stops after peer_timeout, whatever startup_timeout says."""
    from arm_ftc.nodes.command_filter import CommandFilterNode
    for node in isolated_node(CommandFilterNode, '-p', 'peer_timeout:=1.0'):
        node.wait_for(node.expecting)  # its first input came
        node._since = time.monotonic() - 1.5
        node._check_waiting()
        assert node.fault.startswith('command_filter: waited 1.5 s for /command_filter/input '
                                     '(controller) (peer_timeout 1 s)'), node.fault


def test_a_node_whose_plant_left_before_its_first_input_stops(monkeypatch):
    """
    In lockstep a node still waiting for its first input stops once the plant has left.

    The plant leaves the graph when it stops (a fault on step 0, a refusal, a kill): no step
    comes after that. A plant back within peer_timeout is waited for again.
    """
    from arm_ftc.nodes.command_filter import CommandFilterNode
    for node in isolated_node(CommandFilterNode, '-p', 'peer_timeout:=1.0'):
        plants = [1]
        monkeypatch.setattr(node, 'count_publishers', lambda _name: plants[0])
        node._check_waiting()
        plants[0] = 0  # the plant left
        node._check_waiting()
        node._plant_left_at -= 0.9
        node._check_waiting()
        assert node.fault is None
        plants[0] = 1  # started again
        node._check_waiting()
        assert node._plant_left_at is None and node.fault is None
        plants[0] = 0
        node._check_waiting()
        node._plant_left_at -= 1.1
        node._check_waiting()
        assert node.fault == (
            'command_filter: the plant left the graph before /command_filter/input (controller) '
            'came, and none came back within peer_timeout (1 s): start the graph again')


def test_the_recorders_run_begins_at_its_first_step_message(tmp_path):
    """
    A recorder that got part of step 0 stops after peer_timeout, naming what step 0 lacks.

    Before any step message it waits as the others wait for their first input, for ever here:
    robot_description comes before step 0, and a message of no step is only kept apart.
    """
    from arm_ftc.messages import clock_message
    from arm_ftc.nodes.recorder import RecorderNode
    for node in isolated_node(RecorderNode, '-p', 'peer_timeout:=1.0',
                              '-p', f"recorder.output:={tmp_path / 'bag'}"):
        node.intake[topics.CLOCK](clock_message(7_000_000))  # no step of this run
        node._since = time.monotonic() - 1e6
        node._check_waiting()
        assert node.fault is None and node.started_at is None
        node.intake[topics.CLOCK](clock_message(0))  # the plant's step 0
        node._since = time.monotonic() - 1.5
        node._check_waiting()
        assert node.fault is not None and node.fault.startswith(
            'recorder: waited 1.5 s for step 0 on /joint_states (plant), /desired_joint_states '
            '(reference), /command_filter/input (controller), '), node.fault
        assert node.fault.endswith('/controller/state (controller) (peer_timeout 1 s)'), \
            node.fault


def test_a_first_message_that_lacks_readers_stops_the_node_once(monkeypatch):
    """
    A node whose first message still lacks its readers after peer_timeout stops, naming them.

    What it is asked to send after that (free-running, each queued /clock) waits no more.
    """
    from arm_ftc.nodes import common
    from arm_ftc.nodes.reference import ReferenceNode
    for node in isolated_node(ReferenceNode, '-p', 'peer_timeout:=0.1'):
        node.publisher.publish(b'')
        assert node.fault == (
            'reference: after 0.1 s (peer_timeout) its first message still lacks readers: '
            '/desired_joint_states (subscriber controller missing, 0 of 1)'), node.fault
        waits = []
        monkeypatch.setattr(common.time, 'sleep', waits.append)
        node.publisher.publish(b'')
        assert waits == [] and not node.publisher.matched


def test_a_first_message_waits_for_every_reader_listed_not_a_count(monkeypatch):
    """
    A reader the graph does not expect does not stand in for an expected one not yet matched.

    Fast DDS lists a reader before the writer has matched it, and a volatile writer never sends
    a reader what it wrote before: so with `ros2 topic echo` listed and matched, and the
    controller listed but not yet matched, one matched reader is not enough: the message waits
    until both have matched. A reader listed that never matches (its process died, its lease
    not yet over) holds it up for LISTED_GRACE only, once the expected ones have matched; one
    that can never match (another type, or transient local from a volatile writer) not at all.
    """
    from types import SimpleNamespace
    from arm_ftc.nodes import common
    from arm_ftc.nodes.reference import ReferenceNode
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    def reader(node_name, durability=DurabilityPolicy.VOLATILE,
               topic_type='sensor_msgs/msg/JointState'):
        return SimpleNamespace(node_name=node_name, node_namespace='/', topic_type=topic_type,
                               qos_profile=SimpleNamespace(
                                   reliability=ReliabilityPolicy.RELIABLE, durability=durability))
    monkeypatch.setattr(common, 'LISTED_GRACE', 0.05)
    for node in isolated_node(ReferenceNode, '-p', 'peer_timeout:=30.0'):
        listed, counts = [], []
        monkeypatch.setattr(node, 'get_subscriptions_info_by_topic', lambda _name: listed)
        publisher = node.publisher

        def count():  # the echo matched; the controller on the fifth look
            counts.append(len(counts))
            return 2 if len(counts) >= 5 else 1
        monkeypatch.setattr(publisher.publisher, 'get_subscription_count', count)
        assert publisher._readers_due() == (1, 0)  # the controller, before it is listed
        listed += [reader('controller'), reader('_ros2cli_echo'),
                   reader('viewer', DurabilityPolicy.TRANSIENT_LOCAL),
                   reader('other', topic_type='std_msgs/msg/String')]
        assert publisher._readers_due() == (1, 2)
        assert publisher._readers_matched() and len(counts) == 5 and node.fault is None
        # a listed reader that never matches: the message goes after the grace, not peer_timeout
        counts.clear()
        monkeypatch.setattr(publisher.publisher, 'get_subscription_count', lambda: 1)
        assert publisher._readers_matched() and node.fault is None


def test_a_one_node_remap_names_the_topic_and_the_node_it_lacks(config_path):
    """
    `-r controller:joint_states:=js` leaves /joint_states without the controller.

    sim sets startup_timeout (to peer_timeout), so the plant stops and says so.
    """
    result = run_graph(config_path('example1_proposed'), {'duration': 0.1, 'peer_timeout': 0.5},
                       ros_args=['-r', 'controller:joint_states:=js'])
    assert result.fault.startswith('plant: after ') and result.fault.endswith(
        '(startup_timeout 0.5 s) the graph still lacks /joint_states (subscriber controller '
        'missing, 0 of 1)'), result.fault


def test_log_level_debug_shows_the_steps_matched_and_the_bag_batches(tmp_path):
    """`--log-level NODE:=debug`: each step a node matched and answered, the recorder's batches."""
    done = subprocess.run(
        [*ARM_FTC, 'sim', '--params-file', PARAMS, '--duration', '0.003', '--output',
         str(tmp_path / 'bag'), '--ros-args', *[arg for node in NODES for arg in (
             '--log-level', f'{node}:=debug')]],
        env=subprocess_env(), capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert done.returncode == 0, done.stderr
    debug = lines_with(done.stderr, '[DEBUG]')
    for line in ('[plant]: step 2 of 3 made, tau [',
                 '[controller]: step 2 of 3 answered (joint_states, desired_joint_states and '
                 'the filter state of stamp 2000000 ns matched): tau [',
                 '[reference]: answered step 2 of 3; next: /clock (plant)',
                 '[command_filter]: answered step 2 of 3; next: /command_filter/input',
                 '[recorder]: bag: 27 messages, t = 0.000 .. 0.002 s, handed to the writer '
                 'process (3 steps written)'):
        assert any(line in d for d in debug), (line, debug)


def test_log_level_debug_shows_every_rejected_message_in_full(capfd):
    """Free-running, a rejected message is an ERROR at most once a second, a DEBUG line each."""
    from arm_ftc.messages import MessageError
    from arm_ftc.nodes.command_filter import CommandFilterNode
    from rclpy.logging import LoggingSeverity, set_logger_level
    try:
        for node in isolated_node(CommandFilterNode, '-p', 'lockstep:=false', '-r',
                                  'command_filter/input:=alpha', '--log-level',
                                  'command_filter:=debug'):
            for k in range(3):
                node.reject(MessageError(f'bad message {k}'), topics.FILTER_INPUT)
    finally:
        set_logger_level('command_filter', LoggingSeverity.INFO)
    err = capfd.readouterr().err
    assert len(lines_with(err, '[ERROR]')) == 1, err
    assert [line.split('[command_filter]: ')[1] for line in lines_with(err, '[DEBUG]')] == [
        f'rejected message {k + 1} on /alpha: bad message {k}' for k in range(3)], err


def test_sim_prints_progress_every_10_s_off_a_terminal():
    from arm_ftc.cli import _progress_printer
    stream, now = io.StringIO(), [0.0]
    show = _progress_printer(stream, clock=lambda: now[0])
    for now[0], step in ((1.0, 100), (9.9, 990), (10.1, 1010), (15.0, 1500), (20.2, 2020)):
        show(step, 4000)
    assert stream.getvalue().splitlines() == ['sim: step 1010 of 4000 (25 %)',
                                              'sim: step 2020 of 4000 (50 %)']


# -- signals --------------------------------------------------------------------------------------

SIGNAL_ON_IMPORT = """
import importlib.abc
import os
import sys

module, signum, name = sys.argv[1], int(sys.argv[2]), sys.argv[3]


class SignalOnImport(importlib.abc.MetaPathFinder):
    \"\"\"Send the signal to this process as `module` starts to load (its first import).\"\"\"

    def find_spec(self, fullname, path=None, target=None):
        if fullname == module:
            sys.meta_path.remove(self)
            print(f'signal at the import of {fullname}', flush=True)
            os.kill(os.getpid(), signum)  # delivered before kill returns
        return None


sys.meta_path.insert(0, SignalOnImport())
sys.argv = sys.argv[3:]
from arm_ftc import entry
sys.exit(entry.launch(name))
"""


SIM = ['sim', '--params-file', PARAMS, '--no-record']
NODE = ['--ros-args', '--params-file', PARAMS]


@pytest.mark.parametrize('name, argv, module, signum, line', [
    # numpy's C extension imports datetime while it initialises: a KeyboardInterrupt there
    # becomes an ImportError ("PyCapsule_Import could not import module datetime")
    ('plant', NODE, 'datetime', signal.SIGINT, 'plant: interrupted while starting'),
    ('arm-ftc', SIM, 'datetime', signal.SIGINT, 'arm-ftc: interrupted while starting'),
    ('plant', NODE, 'rclpy', signal.SIGTERM, 'plant: interrupted by SIGTERM while starting'),
    ('recorder', NODE, 'numpy', signal.SIGHUP,
     'recorder: interrupted by SIGHUP while starting'),
    # `sim` imports the runner (rclpy) once it runs
    ('arm-ftc', SIM, 'rclpy', signal.SIGINT, 'arm-ftc sim: interrupted')])
def test_a_signal_while_loading_is_one_line(name, argv, module, signum, line, tmp_path):
    """
    A signal as a module starts to load, sent from its import: the window is hit every time.

    Whatever the module (one that a C extension imports as it initialises, one that the program
    imports once it runs), the program ends with one line and 128 + the signal's number.
    """
    done = subprocess.run([sys.executable, '-c', SIGNAL_ON_IMPORT, module, str(int(signum)),
                           name, *argv], env=dds_env(3), cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.stdout == f'signal at the import of {module}\n', done
    assert (done.returncode, done.stderr.splitlines()) == (128 + signum, [line]), done


def test_ctrl_c_while_waiting_for_peers_ends_cleanly(tmp_path):
    process = subprocess.Popen(node_command('plant'), env=dds_env(4), cwd=tmp_path,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert 'waiting for' in process.stderr.readline()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 0 and 'Traceback' not in err, err
    assert 'interrupted by SIGINT before its first step: steps 0 of 20000' in err, err


STUCK_SIM = """
import sys
from arm_ftc.cli import main
from arm_ftc.nodes.controller import ControllerNode
torque = ControllerNode._torque


def stuck(self):
    if self.steps_answered == 100:  # as a huge computation would (controller.substeps: 1e9)
        print('STUCK', flush=True)
        while True:
            pass
    torque(self)


ControllerNode._torque = stuck
sys.exit(main(['sim', '--params-file', sys.argv[1], '--output', sys.argv[2]]))
"""


def test_a_signal_ends_sim_within_a_second_whatever_a_callback_does(tmp_path):
    """
    Stop `sim` with a callback that never returns.

    The signal still ends the run (exit 128 + its number), with the bag closed from the main
    thread holding every completed step.
    """
    bag, signum = tmp_path / 'bag', signal.SIGINT
    process = subprocess.Popen([sys.executable, '-c', STUCK_SIM, PARAMS, str(bag)],
                               env=subprocess_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == 'STUCK'
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 128 + signum, err
    assert 'the executor did not stop within 0.6 s' in err and 'Traceback' not in err, err
    info = run_info(bag)
    assert info['interrupted'] == signal.Signals(signum).name and info['stuck'], info
    recorded = load_run(bag)
    assert len(recorded.t) >= 100
    oracle = simulate(load_config(PARAMS), steps=100)
    np.testing.assert_array_equal(recorded['q'][:100], oracle['q'])


STUCK_RECORDER = """
import sys
from arm_ftc.nodes.common import run_node
from arm_ftc.nodes.recorder import RecorderNode


class StuckRecorder(RecorderNode):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.wall_timer(0.2, self.hang)

    def hang(self):
        print('STUCK', flush=True)
        while True:
            pass


sys.exit(run_node(StuckRecorder))
"""


def test_a_signal_ends_a_node_whose_callback_is_stuck(tmp_path):
    bag = tmp_path / 'bag'
    process = subprocess.Popen(
        [sys.executable, '-c', STUCK_RECORDER, '--ros-args', '--params-file', PARAMS,
         '-p', f'recorder.output:={bag}'],
        env=dds_env(5), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == 'STUCK'
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 128 + signal.SIGTERM, err
    assert 'the executor did not stop within 0.6 s' in err and 'Traceback' not in err, err
    assert (bag / 'metadata.yaml').is_file()  # closed from the main thread
    assert run_info(bag)['interrupted'] == 'SIGTERM'


def test_after_a_signal_a_worker_is_stuck_once_its_spins_stop_returning():
    """
    A worker may drain past STOP_BUDGET while its spins return, up to the caps (in_worker).

    Stuck: no spin returned for STOP_BUDGET since the signal, or the work went on past
    STOP_BUDGET + COMPLETE_STEP_WAIT from the first signal, or STOP_BUDGET from a second.
    """
    signals = ['SIGINT', 'SIGTERM']
    stop = Stopping()
    stop.beat = 0.0
    stop.note(signals[:1], 100.0)
    assert stop.stuck(100.0 + STOP_BUDGET - 0.05, signals) is None
    assert 'within 0.6 s of SIGINT' in str(stop.stuck(100.0 + STOP_BUDGET + 0.05, signals))
    stop.beat = 102.0  # a drain that waits for a step: its spins return
    assert stop.stuck(102.0 + STOP_BUDGET - 0.05, signals) is None
    assert 'within 0.6 s of its last spin, 2.0 s after SIGINT' in str(
        stop.stuck(102.0 + STOP_BUDGET + 0.05, signals))
    cap = 100.0 + STOP_BUDGET + COMPLETE_STEP_WAIT
    stop.beat = cap
    assert stop.stuck(cap - 0.05, signals) is None
    assert 'within 4.1 s of SIGINT' in str(stop.stuck(cap + 0.05, signals))
    stop.note(signals, 101.5)
    stop.beat = 102.0
    assert stop.stuck(101.5 + STOP_BUDGET - 0.05, signals) is None
    assert 'within 0.6 s of a second signal, SIGTERM' in str(
        stop.stuck(101.5 + STOP_BUDGET + 0.05, signals))


def test_a_signal_soon_after_the_first_is_the_same_stop():
    """
    The terminal's SIGINT and the one `ros2 launch` forwards are one stop; a later one is not.

    Only a second stop ends the wait for the step under way (drain) and starts STOP_BUDGET anew.
    """
    stop = Stopping()
    stop.note(['SIGINT'], 100.0)
    stop.note(['SIGINT', 'SIGINT'], 100.0 + SAME_STOP - 0.05)  # launch's, after the terminal's
    assert (stop.seen, stop.signals, stop.again_at) == (2, 1, None)
    stop.beat = 100.0 + SAME_STOP
    assert stop.stuck(100.0 + SAME_STOP + STOP_BUDGET - 0.05, ['SIGINT', 'SIGINT']) is None
    stop.note(['SIGINT', 'SIGINT', 'SIGTERM'], 100.0 + SAME_STOP)
    assert (stop.seen, stop.signals, stop.again_at, stop.second) == (
        3, 2, 100.0 + SAME_STOP, 'SIGTERM')
    stop.beat = 100.0 + SAME_STOP + STOP_BUDGET  # its spins still return
    assert 'of a second signal, SIGTERM' in str(
        stop.stuck(100.0 + SAME_STOP + STOP_BUDGET + 0.05, ['SIGINT', 'SIGINT', 'SIGTERM']))


def session_processes(session):
    """
    Return {pid: start time} of the processes of session `session` (Linux /proc).

    Call it only while the session's leader runs: once it is gone, its id may be another
    session's (ids are reused), so the processes are then told apart by their start time.
    """
    found = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == session:
            found[int(stat.parent.name)] = fields[19]
    return found


def still_running(processes):
    """Return those of {pid: start time} that still run (the same pid, the same start time)."""
    running = {}
    for pid, started in processes.items():
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if fields[19] == started and fields[0] != 'Z':
            running[pid] = started
    return running


def command_line(pid):
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='prctl and /proc')
def test_a_killed_study_leaves_no_process_behind(tmp_path):
    study = tmp_path / 'long.yaml'
    study.write_text(yaml.safe_dump({
        'base': PARAMS, 'set': {'duration': 600.0},
        'vary': {'plant.initial_position': {'values': [[1.35, -1.63], [1.3, -1.6]]}}}))
    process = subprocess.Popen(
        [*ARM_FTC, 'study', str(study), '--out', str(tmp_path / 'out'), '--workers', '2',
         '--quiet'],
        env=subprocess_env(), cwd=tmp_path, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True)
    members = {}  # the study's processes, {pid: start time}, taken while the study runs
    try:
        deadline = time.monotonic() + 90
        runs = []
        while time.monotonic() < deadline and len(runs) < 2 and process.poll() is None:
            members = session_processes(process.pid)
            runs = [p for p in members if 'arm_ftc.study.execute' in command_line(p)]
            time.sleep(0.1)
        assert len(runs) == 2, 'the two runs did not start within 90 s'
        members = session_processes(process.pid)
        process.send_signal(signal.SIGKILL)
        process.wait()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and still_running(members):
            time.sleep(0.1)
        left = {p: command_line(p) for p in still_running(members)}
        assert not left, f'left running 60 s after the study was killed: {left}'
    finally:
        process.kill()
        process.wait()
        for pid in still_running(members):  # never a process that only reuses an id
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass

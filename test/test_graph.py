"""
The node graph: faithful to the ROS-free closed loop, deterministic, isolated, loud on faults.

Graphs run in-process on an executor (no launch_testing).
"""
from pathlib import Path
import signal
import subprocess
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run, run_info, run_parameters
from arm_ftc.bag.reader import bag_topics, read_bag
from arm_ftc.blocks import simulate
from arm_ftc.core.closed_loop import SIGNALS
from arm_ftc.parameters import resolve
from arm_ftc.runner import run_graph
from conftest import ros_domain_id, subprocess_env
import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

STARTED_BYTES = 200_000  # bag bytes on disk: the run is some hundred steps in
START_TIMEOUT = 120.0  # s for a run to get that far, however loaded the machine


def mcap_bytes(bag):
    return next(Path(bag).glob('*.mcap')).read_bytes()


@pytest.mark.parametrize('example, sample', [('example1_proposed', 'new_input'),
                                             ('example2_proposed', 'new_input'),
                                             ('example2_proposed', 'held_input')])
def test_graph_equals_closed_loop(example, sample, config_path, tmp_path):
    """held_input changes only the input the controller reads x2c' with, not the filter state."""
    overrides = {'duration': 1.0, 'command_filter.x2c_dot_sample': sample}
    result = run_graph(config_path(example), overrides, output=tmp_path / 'bag')
    assert not result.fault and result.steps == 1000
    recorded = load_run(tmp_path / 'bag')
    oracle = simulate(resolve(run_parameters(tmp_path / 'bag')))
    assert len(recorded.t) == len(oracle.t) == 1000
    for name, _ in SIGNALS:
        graph, loop = recorded[name], oracle[name]
        if name == 'psi':  # the bag holds psi_k in the next step's joint_states
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_allclose(graph, loop, rtol=0, atol=1e-9, err_msg=name)


def test_same_configuration_same_bag(config_path, tmp_path):
    # Bags are named after their folder (as rosbag2 does), so both are called "bag".
    run_graph(config_path('example1_proposed'), {'duration': 0.5}, output=tmp_path / 'a' / 'bag')
    run_graph(config_path('example1_proposed'), {'duration': 0.5}, output=tmp_path / 'b' / 'bag',
              executor='single')
    assert mcap_bytes(tmp_path / 'a' / 'bag') == mcap_bytes(tmp_path / 'b' / 'bag')


PLACEMENTS = (('in_process', 'in_process'), ('dds', 'in_process'),
              ('dds', 'dds'))  # (transport, recording)


@pytest.mark.parametrize('example', ['example1_proposed', 'example2_proposed'])
def test_in_process_delivery_writes_the_bag_dds_does(example, config_path, tmp_path):
    """
    Write the same bag, byte for byte, with the messages in-process or over DDS.

    The one-process runner hands the nodes their messages in-process, and the recorder too;
    over DDS the recorder is fed in-process or subscribes as in a graph of several processes.
    """
    for transport, recording in PLACEMENTS:
        result = run_graph(config_path(example), {'duration': 0.5},
                           output=tmp_path / f'{transport}_{recording}' / 'bag',
                           transport=transport, recording=recording)
        assert not result.fault and result.steps == 500
        assert (result.transport, result.recording) == (transport, recording)
    bags = {mcap_bytes(tmp_path / f'{t}_{r}' / 'bag') for t, r in PLACEMENTS}
    assert len(bags) == 1


def test_messages_go_over_dds_when_others_may_publish(config_path, tmp_path):
    """
    Wire an isolated graph in-process, and say so; one with probes goes over DDS.

    With probes in the graph or the network joined, only nodes and a recorder on DDS hear or
    hold what others put on the topics.
    """
    isolated = run_graph(config_path('example1_proposed'), {'duration': 0.05},
                         output=tmp_path / 'a')
    assert (isolated.transport, isolated.recording) == ('in_process', 'in_process')
    probed = run_graph(config_path('example1_proposed'), {'duration': 0.05}, output=tmp_path / 'b',
                       extra_nodes=[lambda context: rclpy_node(context, 'probe')])
    assert (probed.transport, probed.recording) == ('dds', 'dds')
    unrecorded = run_graph(config_path('example1_proposed'), {'duration': 0.05})
    assert (unrecorded.transport, unrecorded.recording) == ('in_process', '')
    assert not unrecorded.fault and unrecorded.steps == 50
    with pytest.raises(ValueError, match='recording must be one of'):
        run_graph(config_path('example1_proposed'), {'duration': 0.05}, output=tmp_path / 'c',
                  recording='shared_memory')
    with pytest.raises(ValueError, match='transport must be one of'):
        run_graph(config_path('example1_proposed'), {'duration': 0.05}, transport='shm')
    with pytest.raises(ValueError, match='not with extra_nodes'):
        run_graph(config_path('example1_proposed'), {'duration': 0.05}, transport='in_process',
                  extra_nodes=[lambda context: rclpy_node(context, 'probe')])
    with pytest.raises(ValueError, match="recording='dds' needs transport='dds'"):
        run_graph(config_path('example1_proposed'), {'duration': 0.05}, output=tmp_path / 'd',
                  transport='in_process', recording='dds')


def rclpy_node(context, name):
    from rclpy.node import Node
    return Node(name, context=context)


def test_bag_holds_every_message_of_every_step(config_path, tmp_path):
    result = run_graph(config_path('example2_proposed'), {'duration': 0.25},
                       output=tmp_path / 'bag')
    counts = {name: info['message_count'] for name, info in bag_topics(tmp_path / 'bag').items()}
    assert result.steps == 250
    assert counts == {'/' + t.name.lstrip('/'): 250 for t in topics.TOPICS}


def test_two_graphs_at_once_do_not_hear_each_other(config_path, tmp_path):
    """Two runners on one machine, same ROS_DOMAIN_ID: each bag equals a run alone."""
    run_graph(config_path('example1_proposed'), {'duration': 0.5},
              output=tmp_path / 'alone' / 'example1_proposed')
    env = subprocess_env(ROS_DOMAIN_ID=str(ros_domain_id(5)))
    runs = [subprocess.Popen([sys.executable, '-m', 'arm_ftc.cli', 'sim',
                              '--params-file', config_path(name), '--duration', '0.5',
                              '--output', str(tmp_path / name)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for name in ('example1_proposed', 'example2_proposed')]
    for run in runs:
        _, err = run.communicate(timeout=120)
        assert run.returncode == 0, err.decode()
    alone = mcap_bytes(tmp_path / 'alone' / 'example1_proposed')
    assert mcap_bytes(tmp_path / 'example1_proposed') == alone
    assert load_run(tmp_path / 'example2_proposed').t.size == 500


FREE_RUNNING_RTF = 0.25  # free-running tests' pace: slow enough for a loaded machine


def test_free_running_mode_runs_and_tracks(config_path):
    """
    lockstep: false: the plant runs on a wall-clock timer and holds the latest torque.

    At a quarter of real time, so that a loaded machine still answers (nearly) every step:
    tracking depends on the steps the controller answers.
    """
    result = run_graph(config_path('example2_proposed'),
                       {'duration': 0.5, 'lockstep': False, 'real_time_factor': FREE_RUNNING_RTF})
    assert not result.fault
    assert result.steps == 500
    # Paced by the wall clock, not as fast as possible: no load makes a run shorter than that.
    assert result.wall_time > 0.9 * 0.5 / FREE_RUNNING_RTF
    assert result.final_ote < 0.05  # started at the reference, it stays near it


@pytest.mark.parametrize('record', [False, True])
def test_free_running_run_ends_with_the_plant(record, config_path, tmp_path):
    """
    End a free-running run with the plant's end, answering what is in flight.

    A node that falls behind skips the steps it has passed, so it may never count the last one.
    The plant's timer stops with the plant: at 10,000x it fires without pause, and an executor
    that never falls idle never returns from the drain.
    """
    result = run_graph(config_path('example2_proposed'),
                       {'duration': 0.2, 'lockstep': False, 'real_time_factor': 10000.0},
                       output=tmp_path / 'bag' if record else None)
    assert not result.fault and result.steps == 200
    assert 0 < result.nodes['controller'].steps_answered <= 200
    if record:
        assert bag_topics(tmp_path / 'bag')['/joint_states']['message_count'] == 200


@pytest.mark.parametrize('left_out, named', [
    ('plant', '/clock (plant)'),
    ('reference', '/desired_joint_states (publisher reference missing)'),
    ('command_filter', '/command_filter/output (publisher command_filter missing)'),
    ('controller', '/effort_controller/commands (publisher controller missing)'),
    ('recorder', '/controller/state (subscriber recorder missing, 0 of 1)')])
def test_a_missing_node_is_named(left_out, named, config_path, tmp_path):
    result = run_graph(config_path('example1_proposed'), {'duration': 0.2, 'peer_timeout': 0.5},
                       output=tmp_path / 'bag', leave_out=(left_out,))
    assert result.fault and named in result.fault
    # no figure of a run that made no step (real-time factor, final OTE) means anything
    assert result.summary().startswith('no step ran  executor ') and 'FAULT: ' in \
        result.summary(), result.summary()
    if left_out != 'recorder':
        info = run_info(tmp_path / 'bag')
        assert (info['steps'], info['wall_time_s'], info['real_time_factor']) == (0, 0.0, None)
    if left_out not in ('recorder', 'plant'):  # refused before step 0: only counts strangers
        assert result.nodes['recorder'].done


class BadMessagePublisher:
    """Publishes one bad message on a graph topic after the plant's 50th joint state."""

    def __init__(self, context, topic, message):
        import rclpy
        from sensor_msgs.msg import JointState
        self.node = rclpy.create_node('bad_publisher', context=context)
        self.publisher = self.node.create_publisher(type(message), topic.name, topics.GRAPH_QOS)
        self.node.create_subscription(JointState, topics.JOINT_STATES.name, self.count,
                                      topics.GRAPH_QOS)
        self.message = message
        self.seen = 0

    def count(self, _msg):
        self.seen += 1
        if self.seen == 50:
            self.publisher.publish(self.message)


def joint_state(names, position, velocity, nanosec=49_000_000):
    from sensor_msgs.msg import JointState
    msg = JointState(name=names, position=position, velocity=velocity)
    msg.header.stamp.nanosec = nanosec
    return msg


def clock(nanosec):
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.nanosec = nanosec
    return msg


def stamped_array(data, t=0.049):
    """Return a Float64MultiArray stamped as the graph's are: t in data[0], data_offset 1."""
    from std_msgs.msg import MultiArrayLayout
    return Float64MultiArray(layout=MultiArrayLayout(data_offset=1), data=[t, *data])


NAN, INF = float('nan'), float('inf')
BAD_MESSAGES = [
    (topics.EFFORT_COMMANDS, stamped_array([1.0, 2.0, 3.0]), 'plant', '3 values, expected 2'),
    (topics.EFFORT_COMMANDS, stamped_array([NAN, 0.0]), 'plant', 'non-finite'),
    (topics.EFFORT_COMMANDS, Float64MultiArray(data=[50.0, -50.0]), 'plant',
     "[50.0, -50.0] without the step stamp of the graph's arrays"),
    (topics.JOINT_STATES, joint_state(['shoulder', 'elbow'], [0.0, 0.0], [0.0, 0.0]),
     'controller', "joint names ['shoulder', 'elbow'] do not match"),
    (topics.DESIRED_JOINT_STATES, joint_state(['joint1', 'joint2'], [INF, 0.0], [0.0, 0.0]),
     'controller', 'position holds a non-finite value'),
    (topics.DESIRED_JOINT_STATES, joint_state(['joint1', 'joint2'], [0.0], [0.0, 0.0]),
     'controller', 'position has 1 values, expected 2'),
    (topics.FILTER_INPUT, stamped_array([0.0]), 'command_filter', '1 values, expected 2'),
    # valid messages for a step already answered (from outside the graph)
    (topics.JOINT_STATES, joint_state(['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], 10_000_000),
     'controller', 'joint_states: a message stamped 0.01 s ([0, 0])'),
    (topics.CLOCK, clock(0), 'reference', 'clock: a message stamped 0 s at step '),
    (topics.FILTER_STATE, stamped_array([0.0, 0.0, NAN, 0.0]), 'controller',
     'non-finite'),
]


@pytest.mark.parametrize('topic, message, node, reason', BAD_MESSAGES,
                         ids=[f'{t.name}-{r}' for t, _, _, r in BAD_MESSAGES])
def test_a_bad_message_stops_the_lockstep_run(topic, message, node, reason, config_path,
                                              tmp_path):
    """
    Stop a lockstep run on a rejected message, and keep every step made before it in the bag.

    Every input is checked; the plant never integrates a bad value.
    """
    result = run_graph(
        config_path('example1_proposed'), {'duration': 30.0}, output=tmp_path / 'bag',
        extra_nodes=[lambda context: BadMessagePublisher(context, topic, message).node])
    assert result.fault.startswith(f'{node}: rejected message') and reason in result.fault
    assert result.steps >= 49
    counts = {name: info['message_count'] for name, info in bag_topics(tmp_path / 'bag').items()}
    assert counts['/joint_states'] == result.steps + 1  # every step the plant made
    assert counts[f'/{topic.name}/rejected'] == 1  # the message from outside, kept apart
    # the bag reads as a run: the steps made, and the one under way if it was complete
    assert len(load_run(tmp_path / 'bag').t) - result.steps in (0, 1)
    # What the plant published stayed finite: it never integrated the bad value.
    for message in read_bag(tmp_path / 'bag', ['/joint_states']):
        if list(message.message.name) == ['joint1', 'joint2']:
            assert np.all(np.isfinite(message.message.position))


def test_free_running_mode_holds_the_last_valid_command(config_path):
    """With lockstep false a bad command is logged and dropped, and the run goes on."""
    result = run_graph(config_path('example2_proposed'),
                       {'duration': 0.5, 'lockstep': False, 'real_time_factor': FREE_RUNNING_RTF},
                       extra_nodes=[lambda context: BadMessagePublisher(
                           context, topics.EFFORT_COMMANDS, Float64MultiArray(data=[1.0])).node])
    assert not result.fault and result.steps == 500
    assert result.nodes['plant'].rejected == 1
    assert result.final_ote < 0.05


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_leave_a_complete_bag(config_path, tmp_path, signum):
    """SIGTERM, and SIGHUP (the terminal closed), stop `sim` as Ctrl-C does: the bag is whole."""
    bag = tmp_path / 'bag'
    run = subprocess.Popen([sys.executable, '-m', 'arm_ftc.cli', 'sim',
                            '--params-file', config_path('example1_proposed'),
                            '--duration', '600', '--output', str(bag)],
                           env=subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        # Signal only once chunks of steps are on disk, however loaded the machine.
        deadline = time.monotonic() + START_TIMEOUT
        while sum(f.stat().st_size for f in bag.glob('*.mcap')) < STARTED_BYTES:
            assert time.monotonic() < deadline and run.poll() is None, (
                f'no {STARTED_BYTES} bytes of bag after {START_TIMEOUT:g} s '
                f'(exit status {run.poll()})')
            time.sleep(0.1)
        run.send_signal(signum)
        out, _ = run.communicate(timeout=60)
    finally:
        run.kill()
        run.wait()
    assert run.returncode == 128 + signum
    assert f'interrupted by {signum.name}'.encode() in out
    assert run_info(bag)['interrupted'] == signum.name  # the recorder closed the bag
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    oracle = simulate(resolve(run_parameters(bag)), steps=len(recorded.t))
    np.testing.assert_array_equal(recorded['q'], oracle['q'])


def test_the_reference_answers_each_clock_with_the_next_steps(config_path):
    """
    Answer /clock at t_k with xd(t_k+1) (and, first, step 0's); none past the run.

    These are the values the closed loop uses at t_k+1, so each step's reference waits for the
    controller.
    """
    from arm_ftc.blocks import make_reference
    from arm_ftc.messages import clock_message, JointStateCodec
    from arm_ftc.nodes.reference import ReferenceNode
    from arm_ftc.parameters import load_config
    from arm_ftc.runner import graph_context, ros_arguments
    path, overrides = config_path('example1_proposed'), {'duration': 0.003}
    config = load_config(path, overrides)
    with graph_context(ros_arguments(path, overrides)) as context:
        node = ReferenceNode(context=context)
        try:
            sent = []
            node.publisher.sends = (sent.append,)  # its receivers: this list only
            replies = []
            for k in range(3):
                node._on_clock(clock_message(k * config.period_ns))
                replies.append(len(sent))
            codec = JointStateCodec(config.model.joint_names)
            decoded = [codec.decode(data, 'desired_joint_states') for data in sent]
        finally:
            node.destroy_node()
    assert replies == [2, 3, 3] and node.done
    reference = make_reference(config)
    for k, (stamp, position, velocity, _) in enumerate(decoded):
        assert stamp == k * config.period_ns
        xd, xd_dot = reference.evaluate((k * config.period_ns) / 1e9)
        assert list(position) == list(xd) and list(velocity) == list(xd_dot)


@pytest.mark.parametrize('sample', ['new_input', 'held_input'])
def test_the_filter_answers_each_alpha1_with_its_next_state_and_the_steps_output(sample,
                                                                                 config_path):
    """
    Answer alpha1_k with the state at t_k+1, then x2c, x2c' of step k.

    The state comes first: the controller needs it next. The controller's output map on the
    state before gives the same x2c'.
    """
    from arm_ftc.blocks import make_command_filter
    from arm_ftc.messages import codecs
    from arm_ftc.nodes.command_filter import CommandFilterNode
    from arm_ftc.parameters import load_config
    from arm_ftc.runner import graph_context, ros_arguments
    path = config_path('example2_proposed')
    overrides = {'duration': 0.005, 'command_filter.x2c_dot_sample': sample}
    config = load_config(path, overrides)
    table = codecs(config.model, stamped=True)
    sent = []
    with graph_context(ros_arguments(path, overrides)) as context:
        node = CommandFilterNode(context=context)
        try:
            for publisher, _ in (node.state_out, node.output_out):
                publisher.sends = (
                    lambda data, topic=publisher.topic: sent.append((topic, data)),)
            alphas = [np.array([0.3, -0.2]) * (k + 1) for k in range(5)]
            for k, alpha in enumerate(alphas):
                node._on_input(table[topics.FILTER_INPUT].encode(
                    alpha, stamp_ns=k * config.period_ns))
        finally:
            node.destroy_node()
    assert node.done
    assert [topic for topic, _ in sent] == [topics.FILTER_STATE, topics.FILTER_OUTPUT] * 5
    oracle, output_map = make_command_filter(config), make_command_filter(config)
    state, held = oracle.state, None
    for k, alpha in enumerate(alphas):
        x2c, x2c_dot = oracle.step(alpha)
        sent_state = table[topics.FILTER_STATE].decode(sent[2 * k][1], 'state')
        sent_output = table[topics.FILTER_OUTPUT].decode(sent[2 * k + 1][1], 'output')
        np.testing.assert_array_equal(sent_state, np.array(oracle.state))
        np.testing.assert_array_equal(sent_output, [x2c, x2c_dot])
        mapped = output_map.output_from(state, alpha, held)  # what the controller computes
        np.testing.assert_array_equal(np.array(mapped), [x2c, x2c_dot])
        state, held = tuple(sent_state), alpha

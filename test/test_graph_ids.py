"""
Which messages belong to which graph and step: remaps, namespaces, messages from outside.

The graphs run as `ros2 run` starts them, each executable in its own process over DDS, on a
ROS domain of their own per test; the node-level checks are tested in-process.
"""
import itertools
import os
import re
import signal
import subprocess
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run, run_parameters
from arm_ftc.bag.reader import bag_topics
from arm_ftc.blocks import simulate
from arm_ftc.messages import clock_message, codecs, format_stamp, JointStateCodec
from arm_ftc.nodes.stamps import Filing
from arm_ftc.parameters import load_config, resolve
from conftest import CONFIG, subprocess_env
import numpy as np
import pytest

NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')
EXAMPLE1, EXAMPLE2 = str(CONFIG / 'example1_proposed.yaml'), str(CONFIG / 'example2_proposed.yaml')
WAIT = 180  # s: generous, for a loaded machine; the tests end as soon as the graphs do
_tests = itertools.count()


def ros_env():
    """Return a child environment on a ROS domain of this test's own (xdist-worker aware)."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:]
    worker = int(worker) if worker.isdigit() else 0
    domain = 100 + ((os.getppid() * 13) % 130 + 20 * worker + next(_tests)) % 130
    return subprocess_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def executable(module, *args):
    """Return the command line that runs an entry point as `ros2 run arm_ftc <name>` does."""
    return [sys.executable, '-c', f'import sys; from {module} import main; sys.exit(main())',
            *args]


def start_graph(params, bag, env, *ros_args, duration='0.3'):
    """Start the five nodes, one process each; return {node: Popen}."""
    args = ['--ros-args', '--params-file', params, '-p', f'duration:={duration}',
            '-p', 'peer_timeout:=20.0', '-p', 'wait_for_recorder:=true',
            '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true', *ros_args]
    return {node: subprocess.Popen(executable(f'arm_ftc.nodes.{node}', *args), env=env,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for node in NODES}


def wait_all(processes, what):
    """Wait for every process to exit; return {name: (status, out, err)}; kill all on timeout."""
    deadline = time.monotonic() + WAIT
    results = {}
    try:
        for name, process in processes.items():
            try:
                out, err = process.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f'{name} did not exit within {WAIT} s of waiting for {what}')
            results[name] = (process.returncode, out, err)
    finally:
        for process in processes.values():
            process.kill()
    return results


def assert_equals_the_closed_loop(bag, steps):
    """Check that the bag holds `steps` whole steps, and that they are the ROS-free loop's."""
    recorded = load_run(bag)
    oracle = simulate(resolve(run_parameters(bag)), steps=steps)
    assert len(recorded.t) == steps
    for name in ('q', 'qd', 'tau', 'theta_hat'):
        np.testing.assert_array_equal(recorded[name], oracle[name], err_msg=name)


def mcap_bytes(bag):
    return next(bag.glob('*.mcap')).read_bytes()


def recorded_bytes(bag):
    return sum(f.stat().st_size for f in bag.glob('*.mcap'))


def message_counts(bag):
    return {name: info['message_count'] for name, info in bag_topics(bag).items()}


def test_a_remapped_graph_and_a_namespaced_one_over_processes_on_one_domain(tmp_path):
    """
    Run -r joint_states:=arm_js -r /clock:=/arm1/clock, and -r __ns:=/arm2, at once.

    Ten processes on one domain: the nodes count their peers under the remapped names, each
    graph keeps its clock to itself, so each runs as alone, and each bag holds its own graph
    only, under its names. The remaps on the one-process graph write the same bag, byte for
    byte.
    """
    env = ros_env()
    remaps = ('-r', 'joint_states:=arm_js', '-r', '/clock:=/arm1/clock')
    processes = {}
    for name, params, ros_args in (('remapped', EXAMPLE1, remaps),
                                   ('arm2', EXAMPLE2, ('-r', '__ns:=/arm2'))):
        started = start_graph(params, tmp_path / name / 'bag', env, *ros_args)
        processes.update({f'{name} {node}': p for node, p in started.items()})
    results = wait_all(processes, 'two graphs on one domain')
    assert {n: status for n, (status, *_) in results.items()} == dict.fromkeys(processes, 0), \
        results
    counts = message_counts(tmp_path / 'remapped' / 'bag')
    assert counts['/arm_js'] == counts['/arm1/clock'] == 300
    assert '/joint_states' not in counts and '/clock' not in counts
    assert message_counts(tmp_path / 'arm2' / 'bag') == {
        f'/arm2/{t.name}': 300 for t in topics.TOPICS}
    for name in ('remapped', 'arm2'):
        assert_equals_the_closed_loop(tmp_path / name / 'bag', 300)
    from arm_ftc.runner import run_graph
    run_graph(EXAMPLE1, {'duration': 0.3, 'peer_timeout': 20.0}, output=tmp_path / 'one' / 'bag',
              ros_args=remaps)
    one_process = mcap_bytes(tmp_path / 'one' / 'bag')
    assert one_process == mcap_bytes(tmp_path / 'remapped' / 'bag')


INJECTOR = """
import sys, time
import rclpy
from arm_ftc.topics import GRAPH_QOS
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node('injector')
publisher = node.create_publisher(Float64MultiArray, 'effort_controller/commands', GRAPH_QOS)
seen = []
node.create_subscription(JointState, 'joint_states', seen.append, GRAPH_QOS)
deadline = time.monotonic() + 120
while len(seen) < 50 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
while publisher.get_subscription_count() < 2 and time.monotonic() < deadline:
    time.sleep(0.01)  # the plant and the recorder: a volatile message reaches matched readers
publisher.publish(Float64MultiArray(data=[50.0, -50.0]))
print('sent' if len(seen) >= 50 else 'saw no run', flush=True)
# stay until the graph has left: the plant names this node among the publishers of its fault
while node.count_publishers('joint_states') and time.monotonic() < deadline:
    time.sleep(0.05)
"""


def test_a_foreign_command_over_dds_is_a_fault_and_the_bag_reads(tmp_path, capsys):
    """
    Send one valid-looking tau [50, -50] from another process on effort_controller/commands.

    The plant rejects it (it has no step stamp) and the run ends as a fault naming the topic and
    what arrived; the recorder keeps it apart, so `arm-ftc report` reads the bag, which equals
    the closed loop up to where the run stopped, and says where and why it stopped.
    """
    from arm_ftc.cli import main
    env, bag = ros_env(), tmp_path / 'bag'
    sim = subprocess.Popen(
        [sys.executable, '-m', 'arm_ftc.cli', 'sim', '--params-file', EXAMPLE1, '--duration',
         '60', '--join-network', '--output', str(bag)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    injector = subprocess.Popen([sys.executable, '-c', INJECTOR], env=env,
                                stdout=subprocess.PIPE, text=True)
    results = wait_all({'sim': sim, 'injector': injector}, 'a run with a foreign command')
    assert results['injector'][1].strip() == 'sent'
    status, out, err = results['sim']
    assert status == 1, err
    fault = re.search(r'FAULT: (.*)$', out, re.M).group(1)
    assert re.fullmatch(
        r'plant: rejected message in lockstep: effort_controller/commands: \[50\.0, -50\.0\] '
        r"without the step stamp of the graph's arrays \(data_offset 0, expected 1: data\[0\] "
        r'is t_k\) \(publishers of /effort_controller/commands: /controller, /injector\)',
        fault), fault
    assert message_counts(bag)['/effort_controller/commands/rejected'] == 1
    steps = int(re.match(r'steps (\d+)', out).group(1))
    assert 49 <= steps < 60_000
    recorded = load_run(bag)
    assert len(recorded.t) - steps in (0, 1)
    assert_equals_the_closed_loop(bag, len(recorded.t))
    assert main(['report', str(bag), '--out', str(tmp_path / 'report')]) == 0
    report = capsys.readouterr().out
    assert re.search(rf'STOPPED +after step {len(recorded.t) - 1} \(t = ', report), report
    assert f'the bag holds whole: {fault}' in report
    assert re.search(r'rejected messages +1 by the plant; 1 by the recorder; 1 kept apart on '
                     r'/effort_controller/commands/rejected\n', report), report


# `arm-ftc sim ARGS` once a line (or the end) comes on stdin, its modules loaded before
GATED_SIM = ('import sys; from arm_ftc.cli import main; import arm_ftc.runner; '
             'sys.stdin.readline(); sys.exit(main(sys.argv[1:]))')


def test_later_sims_on_the_network_refuse_and_the_first_runs_on(tmp_path):
    """
    Start `sim --join-network` twice more on the domain of a first one.

    The second starts while the first still waits for its peers (as a user starts two a second
    apart), the third once the first has steps. Each later one stops before its first step with
    one line saying why; the first waits for the second to leave, then runs, is never stopped
    by either, and its bag is the closed loop's.
    """
    env = ros_env()

    def sim(name, duration, *ros_args):
        # the third loads what `arm-ftc sim` imports while the others start, and runs its
        # `sim` once let go (a line on its stdin): seconds of start-up off the first's run
        entry = ['-c', GATED_SIM] if name == 'third' else ['-m', 'arm_ftc.cli']
        with open(tmp_path / f'{name}.out', 'w') as out, \
                open(tmp_path / f'{name}.err', 'w') as err:
            return subprocess.Popen(
                [sys.executable, *entry, 'sim', '--params-file', EXAMPLE1,
                 '--duration', duration, '--join-network', '--output', str(tmp_path / name),
                 *ros_args],
                env=env, stdout=out, stderr=err,
                stdin=subprocess.PIPE if name == 'third' else subprocess.DEVNULL)

    def said(name):
        return tuple((tmp_path / f'{name}.{s}').read_text() for s in ('out', 'err'))

    def wait_until(condition, what):
        deadline = time.monotonic() + WAIT
        while not condition() and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert condition(), f'{what}: exit {first.poll()}, %s' % (said('first'),)

    # the first waits for the second to leave, longer than sim's start-up deadline
    first = sim('first', '600', '--ros-args', '-p', 'peer_timeout:=60.0')
    # a loaded machine may take seconds to name the first graph's nodes: the later ones wait
    # long enough to say why they refuse, not only that a peer was late
    third = sim('third', '0.3', '--ros-args', '-p', 'peer_timeout:=30.0')
    later = {}
    try:
        wait_until(lambda: 'sim: ' in said('first')[1], 'the first sim made its nodes')
        for name in ('second', 'third'):
            if name == 'third':
                wait_until(lambda: recorded_bytes(tmp_path / 'first') >= 100_000, 'the first ran')
                process = third
                process.stdin.close()  # let go: its `sim` starts
            else:
                process = sim(name, '0.3', '--ros-args', '-p', 'peer_timeout:=30.0')
            try:
                later[name] = process.wait(timeout=WAIT)
            except subprocess.TimeoutExpired:
                pytest.fail(f'the {name} sim did not exit in {WAIT} s: %s; the first: %s'
                            % (said(name), said('first')))
            finally:
                process.kill()
        first.send_signal(signal.SIGINT)
        first.wait(timeout=WAIT)
    finally:
        first.kill()
        third.kill()
    for name, status in later.items():
        out, err = said(name)
        assert status == 1, (name, out, err)
        [fault] = [line for line in out.splitlines() if 'FAULT' in line]
        assert ("before this graph's first step: another graph publishes on this graph's "
                'topics; give each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID'
                in fault or 'another graph runs on this ROS domain under the same names' in fault
                # the first graph's clock, past this run's last step, reached a node first
                or "from outside the graph: another graph on this graph's topics" in fault), \
            (name, fault)
    out, err = said('first')
    assert first.returncode == 128 + signal.SIGINT and 'interrupted by SIGINT' in out, \
        f'exit {first.returncode}\nstdout:\n{out}\nstderr:\n{err}'
    # A later graph's node may take this graph's step 0 as its own first input before its plant
    # refuses, and answer it: the first rejects, counts and keeps apart such messages (issue 24
    # asks no more), and its steps stay the closed loop's.
    assert_equals_the_closed_loop(tmp_path / 'first', len(load_run(tmp_path / 'first').t))


# ---------------------------------------------------------------- node and recorder, in-process

PERIOD = 1_000_000  # ns: example1's control period


def make_node(node_class, overrides=None):
    from arm_ftc.runner import graph_context, ros_arguments
    overrides = dict({'duration': 0.005}, **(overrides or {}))
    context = graph_context(ros_arguments(EXAMPLE1, overrides))
    node = node_class(context=context.__enter__())
    for publisher in node.graph_publishers:
        publisher.sends = ()  # no receivers: the test calls the callbacks
    return node, context


def verdicts_due(node):
    """Pass the deadline of every verdict the node defers (GraphNode.reject), then decide it."""
    for topic, (error, _, other) in list(node._unsure.items()):
        node._unsure[topic] = error, 0.0, other
    node._check_unsure()


@pytest.fixture
def graph_node():
    made = []

    def make(node_class, overrides=None):
        made.append(make_node(node_class, overrides))
        return made[-1][0]
    yield make
    for node, context in made:
        node.destroy_node()
        context.__exit__(None, None, None)


def test_each_node_rejects_a_message_for_another_step(graph_node):
    """
    Give each node a duplicate, a message for an answered step, or one ahead.

    Each is rejected and counted, and the fault names the topic, the stamp, the step awaited
    and the values.
    """
    from arm_ftc.nodes.command_filter import CommandFilterNode
    from arm_ftc.nodes.controller import ControllerNode
    from arm_ftc.nodes.plant import PlantNode
    from arm_ftc.nodes.reference import ReferenceNode
    config = load_config(EXAMPLE1, {'duration': 0.005})
    arrays = codecs(config.model, stamped=True)
    joints = JointStateCodec(config.model.joint_names)

    reference = graph_node(ReferenceNode)
    for ns in (0, PERIOD, 0):
        reference._on_clock(clock_message(ns))
    verdicts_due(reference)  # no other publisher of the topic came
    assert reference.steps_answered == 2 and reference.rejected == 1
    assert reference.fault == (
        'reference: rejected message in lockstep: clock: a message stamped 0 s at step 2: for '
        'step 0, which had its message already (a duplicate, or one from outside the graph)')

    command_filter = graph_node(CommandFilterNode)
    alpha = arrays[topics.FILTER_INPUT]
    command_filter._on_input(alpha.encode(np.array([0.5, -0.25]), stamp_ns=0))
    command_filter._on_input(alpha.encode(np.array([1.0, 2.0]), stamp_ns=3 * PERIOD))
    verdicts_due(command_filter)
    assert command_filter.fault == (
        'command_filter: rejected message in lockstep: command_filter/input: a message stamped '
        '0.003 s ([1, 2]) at step 1: for step 3, ahead of step 1')

    controller = graph_node(ControllerNode)
    state = joints.encode(0, np.zeros(2), np.zeros(2), np.zeros(2))
    controller._on_joint_states(state)
    controller._on_joint_states(state)  # step 0's again, while its desired state is on its way
    verdicts_due(controller)
    assert controller.fault == (
        'controller: rejected message in lockstep: joint_states: a message stamped 0 s ([0, 0]): '
        'for step 0, while none is awaited (a duplicate, or one from outside the graph)')
    controller = graph_node(ControllerNode)
    filter_state = arrays[topics.FILTER_STATE]
    for ns in (0, PERIOD):  # no alpha1 sent yet: another graph's states, at its steps 0 and 1
        controller._on_filter_state(filter_state.encode(np.zeros((2, 2)), stamp_ns=ns))
    assert controller.fault == (
        'controller: a command filter state arrived two steps ahead of the step it is for, so '
        "from outside the graph: another graph on this graph's topics, or a probe; give each "
        'graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')

    plant = graph_node(PlantNode)
    tau = arrays[topics.EFFORT_COMMANDS]
    plant._on_command(tau.encode(np.zeros(2), stamp_ns=0))  # before step 0 was published
    assert plant.rejected == 1 and plant.step_index == 0
    assert plant.fault == (
        'plant: rejected message in lockstep: effort_controller/commands: a message stamped 0 s '
        "([0, 0]): before this graph's first step: another graph publishes on this graph's "
        'topics; give each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')


def test_a_running_node_counts_another_graphs_messages_and_goes_on(graph_node):
    """Two nodes named plant publish its clock: another graph, whose messages never stop this."""
    from arm_ftc.nodes.reference import ReferenceNode
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    reference = graph_node(ReferenceNode)
    plants = [Node('plant', context=reference.context) for _ in range(2)]
    try:
        for plant in plants:
            plant.create_publisher(Clock, 'clock', 10)
        deadline = time.monotonic() + WAIT
        while reference.count_publishers('/clock') < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        for ns in (0, PERIOD, 0, 7 * PERIOD):
            reference._on_clock(clock_message(ns))
        assert (reference.steps_answered, reference.rejected, reference.fault) == (2, 2, None)
        reference._on_clock(clock_message(2 * PERIOD))  # its own next step is taken
        assert reference.steps_answered == 3
    finally:
        for plant in plants:
            plant.destroy_node()


def test_a_message_from_another_graph_before_the_first_step_says_so(graph_node):
    from arm_ftc.nodes.reference import ReferenceNode
    reference = graph_node(ReferenceNode)
    reference._on_clock(clock_message(1234 * PERIOD))
    assert reference.fault == (
        'reference: rejected message in lockstep: clock: a message stamped 1.234 s at step 0: '
        "before this graph's first step: another graph publishes on this graph's topics; give "
        'each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')


def test_a_clock_of_the_wrong_size_is_rejected_not_a_traceback(graph_node):
    from arm_ftc.nodes.reference import ReferenceNode
    reference = graph_node(ReferenceNode)
    reference._on_clock(b'\x00\x01\x00\x00\x07')
    assert reference.fault == ('reference: rejected message in lockstep: clock: malformed Clock '
                               '(5 bytes, expected 12)')


def test_the_recorder_files_by_stamp_and_refuses_what_is_no_step():
    """
    File a message under the step its stamp names, and say why any other is no step's.

    Per topic the graph sends steps 0, 1, 2, ... in order.
    """
    config = load_config(EXAMPLE1, {'duration': 0.005})
    filing = Filing(config.model, True, PERIOD, 5, {f'/{t.name}': t for t in topics.TOPICS})
    joints = JointStateCodec(config.model.joint_names)
    tau = codecs(config.model, stamped=True)[topics.EFFORT_COMMANDS]
    zero = np.zeros(2)
    assert filing.reason('/clock', clock_message(2 * PERIOD), 2) == ''
    assert filing.reason('/clock', clock_message(1 * PERIOD), 2) == (
        '/clock: a message stamped 0.001 s (step 1) where step 2 was due')
    assert filing.reason('/clock', clock_message(7 * PERIOD), 2) == (
        '/clock: a message stamped 0.007 s, no step of this run')
    assert filing.reason('/joint_states', joints.encode(PERIOD, zero, zero, zero), 1) == ''
    # the reference's layout (no effort) is not joint_states', whatever the stamp
    assert filing.reason('/joint_states', joints.encode(PERIOD, zero, zero), 1) == (
        '/joint_states: a message of 96 bytes not in the layout the graph sends')
    assert filing.reason('/effort_controller/commands', tau.encode(zero, stamp_ns=0), 0) == ''
    plain = codecs(config.model)[topics.EFFORT_COMMANDS].encode(zero)
    assert filing.reason('/effort_controller/commands', plain, 0) == (
        '/effort_controller/commands: a message of 60 bytes not in the layout the graph sends')
    between = tau.encode(zero, stamp_ns=PERIOD // 2)
    assert filing.reason('/effort_controller/commands', between, 0) == (
        '/effort_controller/commands: a message stamped 0.0005 s, no step of this run')


def test_array_stamps_are_exact_and_honour_data_offset():
    """
    Carry t_k in data[0] of a lockstep array, with data_offset 1.

    Its values are the same as an unstamped reader takes them, and the stamp comes back to the
    nanosecond.
    """
    from arm_ftc.messages import ArrayCodec, MessageError
    stamped, plain = ArrayCodec(['tau'], ['a', 'b'], True), ArrayCodec(['tau'], ['a', 'b'])
    for ns in (0, 1, 999_999_999, 123_456_789_012_345):
        stamp, values = stamped.decode_with_stamp(stamped.encode([1.5, -2.0], stamp_ns=ns), 't')
        assert stamp == ns and values.tolist() == [1.5, -2.0]
        assert stamped.stamp_of(stamped.encode([1.5, -2.0], stamp_ns=ns)) == ns
    assert plain.decode(stamped.encode([1.5, -2.0], stamp_ns=5), 't').tolist() == [1.5, -2.0]
    with pytest.raises(MessageError, match=r'\[1.5, -2.0\] without the step stamp'):
        stamped.decode(plain.encode([1.5, -2.0]), 't')
    assert format_stamp(49_000_000) == '0.049' and format_stamp(3_000_000_000) == '3'


def test_the_in_process_bus_resolves_remaps_as_dds_does(tmp_path):
    """Remap the one-process graph: in-process delivery writes the bag DDS does."""
    from arm_ftc.runner import run_graph
    remaps = ('-r', 'joint_states:=arm_js', '-r', '/clock:=/arm1/clock')
    for transport in ('in_process', 'dds'):
        result = run_graph(EXAMPLE1, {'duration': 0.2}, output=tmp_path / transport / 'bag',
                           transport=transport, recording=transport, ros_args=remaps)
        assert not result.fault and result.steps == 200
    assert mcap_bytes(tmp_path / 'in_process' / 'bag') == mcap_bytes(tmp_path / 'dds' / 'bag')
    assert message_counts(tmp_path / 'dds' / 'bag')['/arm_js'] == 200


def publishers(*names):
    """Return what get_publishers_info_by_topic gives for nodes `names` ('' for unnamed)."""
    from types import SimpleNamespace
    return [SimpleNamespace(node_name=name or '_NODE_NAME_UNKNOWN_', node_namespace='/')
            for name in names]


@pytest.mark.parametrize('seen, fault', [
    # a second plant named at last: another graph, counted
    ([('plant', ''), ('plant', 'plant')], None),
    # an unnamed one that left unnamed: another ROS process's, gone
    ([('plant', ''), ('plant',)], None),
    # named, and of another name: a probe or an injector
    ([('plant', ''), ('injector', 'plant')], ' (publishers of /clock: /injector, /plant)'),
    # none but the graph's own, until the verdict's deadline
    ([('plant',), ('plant',)], ''),
])
def test_a_running_node_waits_to_name_a_rejected_messages_publisher(graph_node, seen, fault):
    """
    Reject a clock for an answered step while its sender's node is not yet named.

    rmw_dds_common names a remote node after its endpoints: the verdict waits for the name
    (GraphNode.reject), and the run goes on unless the sender is no node of the graph's name.
    """
    from arm_ftc.nodes.reference import ReferenceNode
    reference = graph_node(ReferenceNode)
    shown = iter(seen)
    reference.get_publishers_info_by_topic = lambda name: publishers(*next(shown))
    reference._on_clock(clock_message(0))
    reference._on_clock(clock_message(0))  # a duplicate: whose?
    assert (reference.rejected, reference.fault, list(reference._unsure)) == (
        1, None, [topics.CLOCK])
    if fault == '':
        verdicts_due(reference)
    else:
        reference._check_unsure()
    assert reference._unsure == {}
    assert reference.fault == (None if fault is None else (
        'reference: rejected message in lockstep: clock: a message stamped 0 s at step 1: for '
        'step 0, which had its message already (a duplicate, or one from outside the graph)'
        + fault))


def test_a_message_dds_refuses_is_sent_again(graph_node):
    """A reader that takes nothing fills a KEEP_ALL writer's history; the step waits for it."""
    from arm_ftc.nodes.rclpy_private import RCLError
    from arm_ftc.nodes.reference import ReferenceNode
    publisher = graph_node(ReferenceNode).graph_publishers[0]
    tries, tapped = [], []

    def refused_twice(data):
        tries.append(data)
        if len(tries) < 3:
            raise RCLError('cannot publish data')
    publisher.sends = (refused_twice, tapped.append)
    publisher.publish(b'step')
    assert (tries, tapped, publisher.node.fault) == ([b'step'] * 3, [b'step'], None)


def test_a_stopped_recorder_only_counts_strangers_and_drains_at_once(graph_node, tmp_path):
    """
    Give a recorder another graph's clocks before and after it was stopped before step 0.

    Before, it keeps the message apart in its bag; after, it only counts them, and its drain
    ends after one quiet spin however many keep coming.
    """
    from arm_ftc.nodes.recorder import RecorderNode
    from arm_ftc.nodes.spinning import drain
    recorder = graph_node(RecorderNode, {'recorder.output': str(tmp_path / 'bag')})
    clock = recorder.intake[topics.CLOCK]
    clock(clock_message(7 * PERIOD))
    recorder.stop('recorder: refused')
    taken = recorder.progress()

    class Flood:  # a spin delivers one more of another graph's clocks
        spins = 0

        def spin_until_future_complete(self, future, timeout_sec=None):
            self.spins += 1
            clock(clock_message((8 + self.spins) * PERIOD))
    flood = Flood()
    drain(flood, recorder, quiet=0.01)
    assert (flood.spins, recorder.rejected, recorder.progress()) == (1, 2, taken)
    recorder.finish()
    assert message_counts(tmp_path / 'bag')['/clock/rejected'] == 1


def test_a_waiting_plant_lets_a_later_graph_refuse_and_then_starts(graph_node):
    """
    Show a plant that waits for its peers another graph under its names: at once, or later.

    There at its first look, the other graph came first: the plant refuses. Coming after
    FIRST_LOOK, it came later and refuses on its side: the plant waits until it has left, then
    starts (as two sims started a second apart). Unless it sends steps: seen late (discovery on
    a loaded machine) but under way, the other graph came first, and the plant refuses; as it
    does when the other's commands come before discovery has shown its nodes at all.
    """
    from arm_ftc.nodes.plant import FIRST_LOOK, PlantNode
    other = ('2 nodes named /plant publish /clock: another graph runs on this ROS domain under '
             'the same names; give each graph its own namespace (-r __ns:=/arm2) or '
             'ROS_DOMAIN_ID')
    for later in (False, True):
        plant = graph_node(PlantNode)
        plant.settle = 0.0
        plant.start = lambda: setattr(plant, 'started', True)
        missing = [['/joint_states (subscriber controller missing, 1 of 2)']]
        plant.missing_peers = lambda: missing[0]
        shown = iter(['', other, other, ''] if later else [other])
        plant.other_graph = lambda: next(shown)
        if later:
            plant._gather_peers(0.0)  # its first look: alone, a peer still to come
            plant._first_look -= 2 * FIRST_LOOK
            missing[0] = []
            for _ in range(2):
                plant._gather_peers(0.0)
                assert (plant.fault, plant.started) == (None, False)
            plant._gather_peers(0.0)  # it has left
            assert (plant.fault, plant.started) == (None, True)
        else:
            plant._gather_peers(0.0)
            assert plant.fault == f'plant: {other}' and not plant.started
    plant = graph_node(PlantNode)
    plant.settle = 1e9  # discovery not yet settled: it keeps looking
    plant.missing_peers = lambda: []
    shown = iter(['', other])
    plant.other_graph = lambda: next(shown)
    plant._gather_peers(0.0)  # its first look: alone
    assert (plant.fault, plant.started) == (None, False)
    plant._first_look -= 2 * FIRST_LOOK
    plant.rejected = 1  # the other graph's command of one of its steps
    plant._gather_peers(0.0)
    assert plant.fault == f'plant: {other}' and not plant.started
    # its commands came before discovery showed its nodes
    plant = graph_node(PlantNode)
    plant.missing_peers = lambda: []
    plant.other_graph = lambda: ''
    plant.rejected = 1
    plant._gather_peers(0.0)
    assert plant.fault == (
        "plant: a command came on /effort_controller/commands before step 0, another graph's: "
        'another graph runs on this ROS domain under the same names; give each graph its own '
        'namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID') and not plant.started

"""
Each node in its own process: a peer that dies, and Ctrl-C.

The survivors of a killed peer name what they wait for and exit non-zero instead of hanging; on
Ctrl-C every node exits 0. Either way the recorder's bag keeps the steps made.
"""
import signal
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run
from arm_ftc.bag.reader import bag_topics
from conftest import CONFIG, NodeProcesses, ros_domain_id, subprocess_env
import numpy as np
import pytest

NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')
STARTED_BYTES = 200_000  # bag bytes on disk: the run is some hundred steps in
START_TIMEOUT = 120.0  # s for five processes to start and find each other, however loaded
# The plant also gives its peers this long to appear, and five processes that start at once on
# a loaded machine can be seconds apart.
PEER_TIMEOUT = 10.0


def start_graph(bag, folder, domain_id, peer_timeout):
    commands = {node: [sys.executable, '-m', f'arm_ftc.nodes.{node}', '--ros-args',
                       '--params-file', str(CONFIG / 'example1_proposed.yaml'),
                       '-p', 'duration:=600.0', '-p', f'peer_timeout:={peer_timeout}',
                       '-p', 'wait_for_recorder:=true',
                       '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true']
                for node in NODES}
    env = subprocess_env(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return NodeProcesses(commands, env, folder)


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
    not waited for.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(0), PEER_TIMEOUT) as processes:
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


def test_ctrl_c_ends_every_node_cleanly_and_the_bag_is_complete(tmp_path):
    """
    Ctrl-C in a terminal running the graph: SIGINT to every node at once.

    Each exits 0 (it notes the signal, the plant publishes no further step), and the recorder
    drains what is in flight, so its bag holds whole steps.
    """
    bag = tmp_path / 'bag'
    with start_graph(bag, tmp_path, ros_domain_id(1), PEER_TIMEOUT) as processes:
        wait_until_under_way(processes, bag)
        interrupted = time.monotonic() - processes.started
        for node in NODES:
            processes[node].send_signal(signal.SIGINT)
        statuses = processes.wait(what='after SIGINT')
        report = f'SIGINT at {interrupted:.1f} s\n{processes.report()}'
    assert statuses == dict.fromkeys(NODES, 0), report
    assert_whole_steps(bag, report)


@pytest.mark.xfail(strict=True, reason=(
    'after a signal the recorder closes its bag once 0.2 s passed without a message '
    '(nodes/common.run_node: drain(quiet=0.2)), though its queues hold an incomplete step'))
def test_ctrl_c_while_a_node_is_stalled_still_ends_the_bag_on_a_whole_step(tmp_path):
    """
    Ctrl-C while the controller does not run for a second, as a loaded machine may do.

    The controller is stopped (SIGSTOP) before the signals and continued a second later, so
    the step in flight completes only then. The same happens to a sample the recorder's reader
    lost in a full transport buffer: reliable delivery repairs it only after Fast DDS's next
    heartbeat, up to 3 s later, and meanwhile the later samples of its topic wait behind it.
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

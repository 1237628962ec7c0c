"""A peer that dies mid-run, with each node in its own process: the survivors name what they wait
for, exit non-zero instead of hanging, and the recorder's bag keeps the steps made."""
import os
import signal
import subprocess
import sys
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run
from conftest import CONFIG, subprocess_env
import numpy as np

NODES = ('recorder', 'reference', 'command_filter', 'controller', 'plant')


def start(node, params, bag, env):
    return subprocess.Popen(
        [sys.executable, '-m', f'arm_ftc.nodes.{node}', '--ros-args', '--params-file', params,
         '-p', 'duration:=600.0', '-p', 'peer_timeout:=10.0', '-p', 'wait_for_recorder:=true',
         '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_killed_controller_is_reported_and_the_bag_survives(tmp_path):
    bag = tmp_path / 'bag'
    env = subprocess_env(
    ROS_DOMAIN_ID=str(
        40 + os.getpid() %
         50), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    processes = {node: start(node, str(CONFIG / 'example1_proposed.yaml'), bag, env)
                             for node in NODES}
    try:
        # Kill only once the run is under way: chunks of steps are on disk. Five processes can
        # take several seconds to discover each other on a loaded machine, hence the timeout.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and sum(f.stat().st_size for f in bag.glob('*.mcap')) < 200_000:
            time.sleep(0.1)
        processes['controller'].send_signal(signal.SIGKILL)
        results = {node: p.communicate(timeout=60)
                                       for node, p in processes.items() if node != 'controller'}
    finally:
        for p in processes.values():
            p.kill()
    assert processes['plant'].returncode == 1
    assert 'plant: waited' in results['plant'][
        1] and 'effort_controller/commands (controller)' in results['plant'][1]
    assert processes['recorder'].returncode == 1
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    assert np.all(np.isfinite(recorded['q']))


def test_ctrl_c_ends_every_node_cleanly_and_the_bag_is_complete(tmp_path):
    """What `ros2 launch` does on Ctrl-C: SIGINT to every node. Each exits 0 within seconds (it
    notes the signal, the plant publishes no further step), and the recorder drains what is in
    flight, so its bag holds whole steps: every topic the same number of messages, but for the
    reference's, which may hold one more (the next step's, sent ahead: nodes/reference.py)."""
    from arm_ftc.bag.reader import bag_topics
    bag = tmp_path / 'bag'
    env = subprocess_env(ROS_DOMAIN_ID=str(40 + (os.getpid() + 7) %
                         50), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    processes = {node: start(node, str(CONFIG / 'example1_proposed.yaml'), bag, env)
                             for node in NODES}
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and sum(f.stat().st_size for f in bag.glob('*.mcap')) < 200_000:
            time.sleep(0.1)
        for p in processes.values():
            p.send_signal(signal.SIGINT)
        ended = time.monotonic()
        results = {node: p.communicate(timeout=30) for node, p in processes.items()}
        took = time.monotonic() - ended
    finally:
        for p in processes.values():
            p.kill()
    assert {
    node: p.returncode for node, p in processes.items()} == {
        node: 0 for node in NODES}, results
    assert took < 15, took
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    ahead = counts.pop('/' + topics.DESIRED_JOINT_STATES.name)
    assert len(set(counts.values())) == 1 and min(counts.values()) > 100, counts
    assert ahead - counts['/joint_states'] in (0, 1), (ahead, counts)

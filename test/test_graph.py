"""The node graph: faithful to the ROS-free closed loop, deterministic, isolated, and loud when a
peer is missing. Graphs run in-process on an executor (no launch_testing)."""
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from arm_ftc import topics
from arm_ftc.analysis.run import load_run, run_parameters
from arm_ftc.blocks import simulate
from arm_ftc.core.closed_loop import SIGNALS
from arm_ftc.parameters import resolve
from arm_ftc.runner import run_graph
from conftest import subprocess_env


def mcap_bytes(bag):
    return next(Path(bag).glob("*.mcap")).read_bytes()


@pytest.mark.parametrize("example", ["example1_proposed", "example2_proposed"])
def test_graph_equals_closed_loop(example, config_path, tmp_path):
    result = run_graph(config_path(example), {"duration": 3.0}, output=tmp_path / "bag")
    assert not result.fault and result.steps == 3000
    recorded = load_run(tmp_path / "bag")
    oracle = simulate(resolve(run_parameters(tmp_path / "bag")))
    assert len(recorded.t) == len(oracle.t) == 3000
    for name, _ in SIGNALS:
        graph, loop = recorded[name], oracle[name]
        if name == "psi":  # the bag holds psi_k in the next step's joint_states
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_allclose(graph, loop, rtol=0, atol=1e-9, err_msg=name)


def test_same_configuration_same_bag(config_path, tmp_path):
    # Bags are named after their folder (as rosbag2 does), so both are called "bag".
    run_graph(config_path("example1_proposed"), {"duration": 0.5}, output=tmp_path / "a" / "bag")
    run_graph(config_path("example1_proposed"), {"duration": 0.5}, output=tmp_path / "b" / "bag",
              executor="single")
    assert mcap_bytes(tmp_path / "a" / "bag") == mcap_bytes(tmp_path / "b" / "bag")


def test_bag_holds_every_message_of_every_step(config_path, tmp_path):
    from arm_ftc.bag.reader import bag_topics
    result = run_graph(config_path("example2_proposed"), {"duration": 0.25}, output=tmp_path / "bag")
    counts = {name: info["message_count"] for name, info in bag_topics(tmp_path / "bag").items()}
    assert result.steps == 250
    assert counts == {"/" + t.name.lstrip("/"): 250 for t in topics.TOPICS}


def test_two_graphs_at_once_do_not_hear_each_other(config_path, tmp_path):
    """Two runners on one machine, same ROS_DOMAIN_ID: each bag equals a run alone."""
    run_graph(config_path("example1_proposed"), {"duration": 0.5}, output=tmp_path / "alone" / "example1_proposed")
    env = subprocess_env(ROS_DOMAIN_ID="42")
    runs = [subprocess.Popen([sys.executable, "-m", "arm_ftc.cli", "sim", "--params-file",
                              config_path(name), "--duration", "0.5", "--output", str(tmp_path / name)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for name in ("example1_proposed", "example2_proposed")]
    for run in runs:
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err.decode()
    assert mcap_bytes(tmp_path / "example1_proposed") == mcap_bytes(tmp_path / "alone" / "example1_proposed")
    assert load_run(tmp_path / "example2_proposed").t.size == 500


def test_free_running_mode_runs_and_tracks(config_path):
    """lockstep: false: the plant runs on a wall-clock timer and holds the latest torque."""
    result = run_graph(config_path("example2_proposed"),
                       {"duration": 0.5, "lockstep": False, "real_time_factor": 1.0})
    assert not result.fault
    assert result.steps == 500
    assert 0.3 < result.wall_time < 5.0  # paced by the wall clock, not as fast as possible
    assert result.final_ote < 0.05  # started at the reference, it stays near it


@pytest.mark.parametrize("left_out, named", [
    ("plant", "/clock (plant)"), ("reference", "desired_joint_states (publisher reference)"),
    ("command_filter", "command_filter/output (publisher command_filter)"),
    ("controller", "effort_controller/commands (publisher controller)"),
    ("recorder", "controller/state (0 of 1 subscribers: recorder)")])
def test_a_missing_node_is_named(left_out, named, config_path, tmp_path):
    result = run_graph(config_path("example1_proposed"), {"duration": 0.2, "peer_timeout": 0.5},
                       output=tmp_path / "bag", leave_out=(left_out,))
    assert result.fault and named in result.fault


class BadCommandPublisher:
    """Publishes one bad torque command after the plant's 50th joint state."""

    def __init__(self, context, data):
        import rclpy
        from sensor_msgs.msg import JointState
        self.node = rclpy.create_node("bad_publisher", context=context)
        self.publisher = self.node.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS.name,
                                                    topics.GRAPH_QOS)
        self.node.create_subscription(JointState, topics.JOINT_STATES.name, self.count, topics.GRAPH_QOS)
        self.data = data
        self.seen = 0

    def count(self, _msg):
        self.seen += 1
        if self.seen == 50:
            self.publisher.publish(Float64MultiArray(data=self.data))


@pytest.mark.parametrize("data, reason", [([1.0, 2.0, 3.0], "3 values, expected 2"),
                                          ([float("nan"), 0.0], "non-finite")])
def test_a_bad_command_stops_the_lockstep_run(data, reason, config_path, tmp_path):
    result = run_graph(config_path("example1_proposed"), {"duration": 30.0}, output=tmp_path / "bag",
                       extra_nodes=[lambda context: BadCommandPublisher(context, data).node])
    assert "rejected message" in result.fault and reason in result.fault
    # The bag keeps what was on the wire, the bad command included, and every step before it.
    from arm_ftc.bag.reader import read_bag, read_topic_arrays
    states = read_topic_arrays(tmp_path / "bag", "/joint_states")
    assert result.steps >= 49
    assert len(states) == result.steps + 1 and np.all(np.isfinite(states["position"]))
    commands = [m.message.data.tolist() for m in read_bag(tmp_path / "bag", ["/effort_controller/commands"])]
    # tau_0 .. tau_k (the controller answers the last state too) and the bad one.
    assert len(commands) == result.steps + 2
    assert any(len(c) != 2 or not np.all(np.isfinite(c)) for c in commands)


def test_sigterm_leaves_a_complete_bag(config_path, tmp_path):
    bag = tmp_path / "bag"
    run = subprocess.Popen([sys.executable, "-m", "arm_ftc.cli", "sim", "--params-file",
                            config_path("example1_proposed"), "--duration", "600", "--output", str(bag)],
                           env=subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        time.sleep(4.0)
        run.send_signal(signal.SIGTERM)
        out, _ = run.communicate(timeout=60)
    finally:
        run.kill()
    assert run.returncode == 128 + signal.SIGTERM
    assert b"interrupted by SIGTERM" in out
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    oracle = simulate(resolve(run_parameters(bag)), steps=len(recorded.t))
    np.testing.assert_array_equal(recorded["q"], oracle["q"])

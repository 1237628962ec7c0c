"""A peer that dies mid-run, with each node in its own process: the survivors name what they wait
for, exit non-zero instead of hanging, and the recorder's bag keeps the steps made."""
import os
import signal
import subprocess
import sys
import time

import numpy as np

from arm_ftc.analysis.run import load_run
from conftest import CONFIG, subprocess_env

NODES = ("recorder", "reference", "command_filter", "controller", "plant")


def start(node, params, bag, env):
    return subprocess.Popen(
        [sys.executable, "-m", f"arm_ftc.nodes.{node}", "--ros-args", "--params-file", params,
         "-p", "duration:=600.0", "-p", "peer_timeout:=10.0", "-p", "wait_for_recorder:=true",
         "-p", f"recorder.output:={bag}", "-p", "recorder.overwrite:=true"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_killed_controller_is_reported_and_the_bag_survives(tmp_path):
    bag = tmp_path / "bag"
    env = subprocess_env(ROS_DOMAIN_ID=str(40 + os.getpid() % 50), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    processes = {node: start(node, str(CONFIG / "example1_proposed.yaml"), bag, env) for node in NODES}
    try:
        # Kill only once the run is under way: chunks of steps are on disk. Five processes can
        # take several seconds to discover each other on a loaded machine, hence the timeout.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and sum(f.stat().st_size for f in bag.glob("*.mcap")) < 200_000:
            time.sleep(0.1)
        processes["controller"].send_signal(signal.SIGKILL)
        results = {node: p.communicate(timeout=60) for node, p in processes.items() if node != "controller"}
    finally:
        for p in processes.values():
            p.kill()
    assert processes["plant"].returncode == 1
    assert "plant: waited" in results["plant"][1] and "effort_controller/commands (controller)" in results["plant"][1]
    assert processes["recorder"].returncode == 1
    recorded = load_run(bag)
    assert len(recorded.t) > 100
    assert np.all(np.isfinite(recorded["q"]))

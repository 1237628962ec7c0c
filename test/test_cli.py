"""Bad input at the command line: exit status 2 and one line naming what was wrong, no traceback."""
import subprocess
import sys

import pytest

from conftest import CONFIG, subprocess_env


def run(*argv):
    done = subprocess.run([sys.executable, *argv], env=subprocess_env(), capture_output=True,
                          text=True, timeout=120)
    return done.returncode, done.stderr.strip().splitlines()


def bad_file(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return str(path)


GOOD = (CONFIG / "example1_proposed.yaml").read_text()


@pytest.mark.parametrize("make, message", [
    (lambda tmp: str(tmp / "missing.yaml"), "does not exist"),
    (lambda tmp: bad_file(tmp, "/**:\n  ros__parameters: [unclosed\n"), "is not valid YAML"),
    (lambda tmp: bad_file(tmp, GOOD.replace("    duration: 20.0\n", "    duration: 20.0\n    durration: 1.0\n")),
     "unknown parameter 'durration'; did you mean 'duration'?"),
    (lambda tmp: bad_file(tmp, GOOD.replace("gamma_numerator: 3", "gamma_numerator: 4")),
     "'controller.gamma_numerator' = 4: must be an odd positive integer"),
    (lambda tmp: bad_file(tmp, GOOD.replace("right: [1.0, 1.0]", "right: [1.0, -1.0]")),
     "'plant.backlash.right'"),
    (lambda tmp: bad_file(tmp, GOOD.replace("control_period: 0.001", "control_period: .nan")),
     "'control_period' = nan: must be finite"),
])
def test_sim_rejects_bad_configuration(make, message, tmp_path):
    status, lines = run("-m", "arm_ftc.cli", "sim", "--params-file", make(tmp_path), "--no-record")
    assert status == 2
    assert len(lines) == 1 and message in lines[0], lines


@pytest.mark.parametrize("node, text, message", [
    ("controller", "/**:\n  ros__parameters: [unclosed\n", "is not valid YAML"),
    ("plant", GOOD.replace("left: [-1.0, -1.0]", "left: [-1.0, 1.0]"), "'plant.backlash.left'"),
    ("command_filter", GOOD.replace("discretisation: explicit", "discretisation: trapezoid"),
     "must be one of explicit, implicit"),
    ("reference", GOOD.replace("type: sinusoid", "type: chirp"), "must be one of sinusoid, setpoint"),
    ("controller", GOOD.replace("adaptation_gain: [0.1, 0.1, 0.1]", "adaptation_gain: [0.1, 0.1]"),
     "must have 3 (diagonal) or 9 (full) entries"),
])
def test_a_node_rejects_bad_configuration(node, text, message, tmp_path):
    status, lines = run("-m", f"arm_ftc.nodes.{node}", "--ros-args", "--params-file", bad_file(tmp_path, text))
    assert status == 2
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith(node), lines

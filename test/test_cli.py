"""Bad input at the command line: exit status 2, one line naming what was wrong, no traceback."""
import subprocess
import sys

from conftest import CONFIG, subprocess_env
import numpy as np
import pytest


def run(*argv):
    done = subprocess.run([sys.executable, *argv], env=subprocess_env(), capture_output=True,
                          text=True, timeout=120)
    return done.returncode, done.stderr.strip().splitlines()


def bad_file(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    return str(path)


GOOD = (CONFIG / 'example1_proposed.yaml').read_text()


@pytest.mark.parametrize('make, message', [
    (lambda tmp: str(tmp / 'missing.yaml'), 'does not exist'),
    (lambda tmp: bad_file(tmp, '/**:\n  ros__parameters: [unclosed\n'), 'is not valid YAML'),
    (lambda tmp: bad_file(tmp, GOOD.replace('    duration: 20.0\n',
                                            '    duration: 20.0\n    durration: 1.0\n')),
     "unknown parameter 'durration'; did you mean 'duration'?"),
    (lambda tmp: bad_file(tmp, GOOD.replace('gamma_numerator: 3', 'gamma_numerator: 4')),
     "'controller.gamma_numerator' = 4: must be an odd positive integer"),
    (lambda tmp: bad_file(tmp, GOOD.replace('right: [1.0, 1.0]', 'right: [1.0, -1.0]')),
     "'plant.backlash.right'"),
    (lambda tmp: bad_file(tmp, GOOD.replace('control_period: 0.001', 'control_period: .nan')),
     "'control_period' = nan: must be finite"),
])
def test_sim_rejects_bad_configuration(make, message, tmp_path):
    status, lines = run('-m', 'arm_ftc.cli', 'sim', '--params-file', make(tmp_path), '--no-record')
    assert status == 2
    assert len(lines) == 1 and message in lines[0], lines


def test_sim_refuses_in_process_transport_on_the_network():
    status, lines = run('-m', 'arm_ftc.cli', 'sim',
                        '--params-file', str(CONFIG / 'example1_proposed.yaml'),
                        '--no-record', '--join-network', '--transport', 'in_process')
    assert status == 2
    assert len(lines) == 1 and '--join-network needs dds' in lines[0], lines


@pytest.mark.parametrize('node, text, message', [
    ('controller', '/**:\n  ros__parameters: [unclosed\n', 'is not valid YAML'),
    ('plant', GOOD.replace('left: [-1.0, -1.0]', 'left: [-1.0, 1.0]'), "'plant.backlash.left'"),
    ('command_filter', GOOD.replace('discretisation: explicit', 'discretisation: trapezoid'),
     'must be one of explicit, implicit'),
    ('reference', GOOD.replace('type: sinusoid', 'type: chirp'),
     'must be one of sinusoid, setpoint'),
    ('controller', GOOD.replace('adaptation_gain: [0.1, 0.1, 0.1]', 'adaptation_gain: [0.1, 0.1]'),
     'must have 3 (diagonal) or 9 (full) entries'),
])
def test_a_node_rejects_bad_configuration(node, text, message, tmp_path):
    status, lines = run('-m', f'arm_ftc.nodes.{node}',
                        '--ros-args', '--params-file', bad_file(tmp_path, text))
    assert status == 2
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith(node), lines


def test_recover_turns_a_killed_recording_into_a_readable_bag(tmp_path):
    """
    Recover a bag cut where SIGKILL leaves it: every complete chunk, loadable like any bag.

    A recorder killed with SIGKILL leaves no summary and a torn last chunk.
    """
    from arm_ftc.analysis.run import load_run
    from arm_ftc.runner import run_graph
    run_graph(str(CONFIG / 'example1_proposed.yaml'), {'duration': 2.0}, output=tmp_path / 'bag')
    whole = next((tmp_path / 'bag').glob('*.mcap')).read_bytes()
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(whole[:len(whole) * 2 // 3])  # what SIGKILL leaves: no summary, a torn end
    status, lines = run('-m', 'arm_ftc.cli', 'recover', str(broken), str(tmp_path / 'recovered'))
    assert status == 0 and lines == []
    recovered, original = load_run(tmp_path / 'recovered'), load_run(tmp_path / 'bag')
    assert 0 < len(recovered.t) < len(original.t)
    np.testing.assert_array_equal(recovered['q'], original['q'][:len(recovered.t)])


def test_every_command_has_its_own_help():
    from arm_ftc.cli import build_parser
    commands = build_parser()._subparsers._group_actions[0].choices
    for name, parser in commands.items():
        assert parser.prog.endswith(name), name
        text = parser.format_help()
        assert text.startswith(f'usage: {parser.prog}'), name
    assert 'broken' in commands['recover'].format_help()

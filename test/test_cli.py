"""
Bad input at the command line: exit status 2, one line naming what was wrong, no traceback.

Each console script (arm-ftc, sim, report and the five node executables) refuses one bad input
as a process of its own: the exit status and stderr of the real program, and for arm-ftc and
report an answer without loading numba or rclpy. The other cases run the console script in
this process (run_entry_points.run_script), in an empty working directory that stays empty;
test_bad_input runs every console script over its corpus of bad inputs.
"""
from pathlib import Path
import subprocess
import sys

from conftest import CONFIG, subprocess_env
import numpy as np
import pytest
from run_entry_points import run_script

EXAMPLE = str(CONFIG / 'example1_proposed.yaml')
GOOD = Path(EXAMPLE).read_text()


def bad_file(tmp_path, text, name='bad.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.fixture
def empty_cwd(tmp_path, monkeypatch):
    """Run in an empty working directory; check at the end that nothing was written there."""
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    yield cwd
    assert list(cwd.iterdir()) == []


def in_process(*argv):
    """Run console script argv[0] with argv[1:] here; return (status, stderr lines)."""
    status, _, err = run_script(*argv)
    return status, err


# What `arm-ftc --help` and an argument error must not load: the parameters, numba (which the
# parameters load with the arm models), rclpy, matplotlib.
HEAVY = {'arm_ftc.parameters', 'numba', 'rclpy', 'matplotlib'}


def run_process(*argv, cwd):
    """
    Run `python -X importtime -m arm_ftc.entry ARGV` in `cwd`.

    Return (exit status, stdout, the lines of stderr, the modules imported).
    """
    done = subprocess.run([sys.executable, '-X', 'importtime', '-m', 'arm_ftc.entry', *argv],
                          env=subprocess_env(), capture_output=True, text=True, timeout=120,
                          cwd=cwd)
    lines = done.stderr.splitlines()
    imported = {line.split('|')[-1].strip() for line in lines if line.startswith('import time:')}
    return (done.returncode, done.stdout,
            [line for line in lines if not line.startswith('import time:')], imported)


# One bad input per program, run as the process `ros2 run` or a shell starts: (script, its
# arguments given the folder of the bad files, what its one line says, whether it must answer
# without the HEAVY modules).
AS_PROCESSES = [
    ('arm-ftc', lambda tmp: ['sim', '--params-file', EXAMPLE, '--duration', 'nan'],
     "arm-ftc sim: argument --duration: 'nan' is not a number > 0", True),
    ('sim', lambda tmp: ['--no-record', '--ros-args', '--params-file', bad_file(
        tmp, GOOD.replace('gamma_numerator: 3', 'gamma_numerator: 4'))],
     "'controller.gamma_numerator' = 4: must be an odd positive integer", False),
    ('report', lambda tmp: [str(tmp / 'bag'), '--band', 'nan'],
     "arm-ftc report: argument --band: 'nan' is not a number > 0", True),
    ('controller', lambda tmp: ['--ros-args', '--params-file',
                                bad_file(tmp, '/**:\n  ros__parameters: [unclosed\n')],
     'is not valid YAML', False),
    ('plant', lambda tmp: ['--ros-args', '--params-file', bad_file(
        tmp, GOOD.replace('left: [-1.0, -1.0]', 'left: [-1.0, 1.0]'))], "'plant.backlash.left'",
     False),
    ('command_filter', lambda tmp: ['--ros-args', '--params-file', bad_file(
        tmp, GOOD.replace('discretisation: explicit', 'discretisation: trapezoid'))],
     'must be one of explicit, implicit', False),
    ('reference', lambda tmp: ['--ros-args', '--params-file', bad_file(
        tmp, GOOD.replace('type: sinusoid', 'type: chirp'))], 'must be one of sinusoid, setpoint',
     False),
    ('recorder', lambda tmp: ['--ros-args', '--params-file', EXAMPLE, '-p',
                              f"recorder.output:={tmp / 'bag'}"],
     'holds a bag already: replace it with --overwrite', False),
]


@pytest.mark.parametrize('script, arguments, message, light', AS_PROCESSES,
                         ids=[case[0] for case in AS_PROCESSES])
def test_each_console_script_refuses_bad_input_as_a_process(script, arguments, message, light,
                                                            tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    status, _, lines, imported = run_process(script, *arguments(tmp_path), cwd=cwd)
    prefix = f"{'arm-ftc ' if script in ('sim', 'report') else ''}{script}"
    assert (status, len(lines)) == (2, 1), lines
    assert lines[0].startswith(prefix) and message in lines[0], lines
    assert not (light and HEAVY & imported), HEAVY & imported
    assert list(cwd.iterdir()) == []


def test_help_loads_neither_numba_nor_rclpy(tmp_path):
    status, out, lines, imported = run_process('arm-ftc', '--help', cwd=tmp_path)
    assert (status, lines) == (0, []) and out.startswith('usage: arm-ftc ')
    assert not HEAVY & imported, HEAVY & imported


def test_a_node_rejects_bad_configuration(tmp_path, empty_cwd):
    path = bad_file(tmp_path, GOOD.replace('adaptation_gain: [0.1, 0.1, 0.1]',
                                           'adaptation_gain: [0.1, 0.1]'))
    status, lines = in_process('controller', '--ros-args', '--params-file', path)
    assert status == 2
    assert len(lines) == 1 and lines[0].startswith('controller: ') and (
        'must have 3 (diagonal) or 9 (full) entries' in lines[0]), lines


@pytest.mark.parametrize('make, message', [
    (lambda tmp: str(tmp / 'missing.yaml'), 'does not exist'),
    (lambda tmp: bad_file(tmp, GOOD.replace('    duration: 20.0\n',
                                            '    duration: 20.0\n    durration: 1.0\n')),
     "unknown parameter 'durration'; did you mean 'duration'?"),
    (lambda tmp: bad_file(tmp, '/**:\n  ros__parameters: [unclosed\n'), 'is not valid YAML'),
    (lambda tmp: bad_file(tmp, GOOD.replace('right: [1.0, 1.0]', 'right: [1.0, -1.0]')),
     "'plant.backlash.right'"),
    (lambda tmp: bad_file(tmp, GOOD.replace('control_period: 0.001', 'control_period: .nan')),
     "'control_period' = nan: must be finite"),
])
def test_sim_rejects_bad_configuration(make, message, tmp_path, empty_cwd):
    status, lines = in_process('arm-ftc', 'sim', '--params-file', make(tmp_path), '--no-record')
    assert status == 2
    assert len(lines) == 1 and lines[0].startswith('arm-ftc sim: ') and message in lines[0], lines


def test_sim_refuses_in_process_transport_on_the_network(empty_cwd):
    status, lines = in_process('arm-ftc', 'sim', '--params-file', EXAMPLE, '--no-record',
                               '--join-network', '--transport', 'in_process')
    assert status == 2
    assert len(lines) == 1 and '--join-network needs dds' in lines[0], lines


def test_recover_turns_a_killed_recording_into_a_readable_bag(tmp_path):
    """
    Recover a bag cut where SIGKILL leaves it: every complete chunk, loadable like any bag.

    A recorder killed with SIGKILL leaves no summary and a torn last chunk.
    """
    from arm_ftc.analysis.run import load_run
    from arm_ftc.runner import run_graph
    # 1 s of example 1: two chunks, the first of them in the first two thirds of the file
    run_graph(EXAMPLE, {'duration': 1.0}, output=tmp_path / 'bag')
    whole = next((tmp_path / 'bag').glob('*.mcap')).read_bytes()
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(whole[:len(whole) * 2 // 3])  # what SIGKILL leaves: no summary, a torn end
    status, lines = in_process('arm-ftc', 'recover', str(broken), str(tmp_path / 'recovered'))
    assert status == 1 and lines == []  # 1: the torn end was lost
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

"""Metrics on hand-computed synthetic runs; report, compare and reproduce write what they say."""
import json
import math
from pathlib import Path
import re
import sys
from types import SimpleNamespace

from arm_ftc.analysis import figures, report
from arm_ftc.analysis.metrics import ote, run_metrics, settling_time
from arm_ftc.analysis.report import EXAMPLES, format_run, load, PAPER_RUNS, Run, verdict
from arm_ftc.analysis.run import load_run
from arm_ftc.cli import main, report_main
from arm_ftc.core.closed_loop import Trajectory
from conftest import CONFIG
import numpy as np
import pytest

# OTE samples at t = 0, 0.1, ..., 0.9 s. With band 0.1 the last sample outside is t = 0.3 (0.2),
# so the run settles at t = 0.4.
OTE = np.array([1.0, 0.5, 0.05, 0.2, 0.08, 0.05, 0.05, 0.02, 0.02, 0.02])


def synthetic(ote_values, t=None):
    """Make a 2-joint, 3-parameter Trajectory whose joint errors are 0.6 and 0.8 times OTE."""
    ote_values = np.asarray(ote_values, dtype=float)
    steps = len(ote_values)
    t = np.arange(steps) * 0.1 if t is None else t
    xd = np.column_stack([np.sin(t), np.cos(t)])
    q = xd + np.column_stack([0.6 * ote_values, -0.8 * ote_values])
    tau = np.zeros((steps, 2))
    tau[:, 0] = 1.0
    tau[2, 0] = -4.0           # joint 1: peak |tau| 4, RMS sqrt((9 + 16) / 10)
    tau[:, 1] = np.arange(steps) % 2 * 2.0   # joint 2: 0, 2, 0, 2 ...: peak 2, RMS sqrt(2)
    psi = tau * 0.5
    psi[-1] = np.nan           # as in a recorded run
    if steps > 5:
        psi[5, 1] = 3.0        # joint 2: one 3 among the 1s
    theta_hat = np.column_stack([np.linspace(0, 1, steps), np.full(steps, 2.0), -np.arange(steps)])
    signals = {'q': q, 'xd': xd, 'tau': tau, 'psi': psi, 'theta_hat': theta_hat}
    return Trajectory(t, signals)


def test_ote_is_the_norm_of_q_minus_xd():
    np.testing.assert_allclose(ote(synthetic(OTE)), OTE, rtol=0, atol=1e-15)


def test_metrics_by_hand():
    m = run_metrics(synthetic(OTE), band=0.1, start=0.5, parameter_names=['a1', 'a2', 'a3'],
                    run_info={'wall_time_s': 0.5, 'steps': 10, 'steps_per_second': 20.0,
                              'executor': 'EventsExecutor', 'fault': ''})
    assert m.settling_time == pytest.approx(0.4) and m.settled
    # window t >= 0.5: 0.05, 0.05, 0.02, 0.02, 0.02
    steady_rms = math.sqrt((2 * 0.05 ** 2 + 3 * 0.02 ** 2) / 5)
    assert m.steady_complete and m.steady_note == ''
    assert m.steady_rms == pytest.approx(steady_rms, rel=1e-12)
    assert m.steady_max == pytest.approx(0.05)
    assert m.max_ote == 1.0 and m.final_ote == pytest.approx(0.02)
    np.testing.assert_allclose(m.joint_rms, [0.6 * steady_rms, 0.8 * steady_rms], rtol=1e-12)
    np.testing.assert_allclose(m.tau_peak, [4.0, 2.0])
    np.testing.assert_allclose(m.tau_rms, [math.sqrt(25 / 10), math.sqrt(2.0)])
    # psi rows 0..8 (row 9 NaN): joint 1 = 0.5 (x8) and -2 at row 2; joint 2 = 0, 1, 0, 1, 0, 3, 0,
    # 1, 0
    np.testing.assert_allclose(m.psi_peak, [2.0, 3.0])
    np.testing.assert_allclose(m.psi_rms, [math.sqrt((8 * 0.25 + 4) / 9), math.sqrt((3 + 9) / 9)])
    assert m.peak_tau == 4.0 and m.peak_psi == 3.0
    assert m.theta_hat_final == {'a1': 1.0, 'a2': 2.0, 'a3': -9.0}
    assert m.joint_names == ['joint1', 'joint2']
    assert m.wall['steps_per_second'] == 20.0
    assert m.wall['real_time_factor'] == pytest.approx(10 * 0.1 / 0.5)


def test_settling_edge_cases():
    t = np.arange(5) * 0.25
    assert settling_time(t, [0.01, 0.02, 0.1, 0.0, 0.05], 0.1) == 0.0      # always inside
    assert settling_time(t, [0.01, 0.02, 0.1, 0.0, 0.5], 0.1) == math.inf  # leaves at the end
    assert settling_time(t, [0.5, 0.5, 0.5, 0.05, 0.05], 0.1) == 0.75
    assert settling_time(t, [0.0, np.nan, 0.0, 0.0, 0.0], 0.1) == 0.5      # NaN is outside
    assert settling_time(t, [0.5, 0.5, 0.05, 0.05, 0.05], 1.0) == 0.0      # wider band


def test_never_settled_and_short_run_are_flagged_and_json_safe():
    m = run_metrics(synthetic([0.5, 0.4, 0.3]), band=0.1, start=5.0)
    assert m.settling_time == math.inf and not m.settled
    # the run (t = 0, 0.1, 0.2 s) ends before 5 s: the window is its second half, t >= 0.1 s
    assert not m.steady_complete and m.start == 0.1
    assert m.steady_rms == pytest.approx(math.sqrt((0.4 ** 2 + 0.3 ** 2) / 2))
    assert m.steady_max == pytest.approx(0.4)
    assert m.joint_rms == pytest.approx([0.6 * m.steady_rms, 0.8 * m.steady_rms])
    assert m.steady_note == ('run ends at t = 0.2 s, before the steady-state window t >= 5 s: '
                             'the steady figures are over its second half, t >= 0.1 s')
    d = json.loads(json.dumps(m.to_dict(), allow_nan=False))
    assert d['settling_time'] is None and d['settled'] is False
    assert d['steady_rms'] == m.steady_rms and d['steady_complete'] is False
    assert d['parameter_names'] == ['theta1', 'theta2', 'theta3'] and d['wall'] == {}


def test_metrics_on_the_ros_free_closed_loop(config_path):
    from arm_ftc.blocks import simulate
    from arm_ftc.parameters import load_config
    trajectory = simulate(load_config(config_path('example1_proposed'), {'duration': 0.05}))
    m = run_metrics(trajectory, start=0.02)
    assert m.steps == 50 and m.steady_complete
    assert m.final_ote == pytest.approx(trajectory.ote[-1])  # x1_tilde = q - xd


def test_decimate_keeps_the_extremes():
    t = np.arange(100_000) * 1e-3
    y = np.sin(t)
    y[12_345] = 7.0
    y[54_321] = -9.0
    td, yd = figures.decimate(t, y, max_points=3000)
    assert len(td) <= 3100 and yd.max() == 7.0 and yd.min() == -9.0
    assert td[0] == t[0] and td[-1] == t[-1] and np.all(np.diff(td) > 0)
    np.testing.assert_array_equal(yd, np.interp(td, t, y))  # samples are taken, not averaged


def _run(name, steady_rms):
    """Make a Run with synthetic metrics, labelled from its gains as a real run is."""
    m = run_metrics(synthetic(OTE), start=0.5, name=name)
    m.steady_rms = steady_rms
    gains = {'controller.phi1': 1.0} if 'proposed' in name else {'controller.phi1': 0.0}
    return Run(Path(name), name, None, gains, '', {}, None, m)


def test_verdict_names_the_lowest_run_even_if_it_is_a_baseline():
    runs = [_run('ex_proposed', 2e-3), _run('ex_baseline_case1', 5e-3),
            _run('ex_baseline_case3', 1e-3)]
    assert [r.controller_label for r in runs] == ['proposed', 'baseline case I',
                                                  'baseline case III']
    text = verdict('Example 2', runs, 0.5)
    headline = text.split('.**')[0]
    assert 'Example 2: `ex_baseline_case3` (baseline case III)' in headline
    assert 'does **not** have the lowest' in text and '2 times' in text
    runs[0].metrics.steady_rms = 1e-4
    text = verdict('Example 1', runs, 0.5)
    assert 'Example 1: `ex_proposed` (proposed)' in text.split('.**')[0]
    assert 'proposed controller wins' in text and '`ex_baseline_case3`' in text


# ------------------------------------------------------------------------------ recorded runs
def record_bags(folder):
    from arm_ftc.runner import run_graph
    out = {}
    for name in ('example1_proposed', 'example1_baseline_case3'):
        result = run_graph(str(CONFIG / f'{name}.yaml'), {'duration': 0.3}, output=folder / name,
                           overwrite=True)
        assert not result.fault
        out[name] = folder / name
    return out


@pytest.fixture(scope='session')
def bags(shared):
    """Two recorded 0.3 s runs, made once per session (conftest.shared)."""
    return shared('analysis_bags', record_bags)


PNGS = ('tracking.png', 'theta_hat.png', 'filter.png', 'ote.png', 'torque.png')


def test_report_prints_the_table_and_writes_the_figures(bags, capsys):
    bag = bags['example1_proposed']
    assert main(['report', str(bag), '--start', '0.1']) == 0
    out = capsys.readouterr().out
    assert 'settling time (band 0.1 rad)' in out and 'steady RMS OTE (t >= 0.1 s)' in out
    assert 'joint1' in out and 'peak |tau|' in out and 'a1' in out and 'steps/s' in out
    for png in PNGS:  # default --out is BAG/report
        assert (bag / 'report' / png).stat().st_size > 1000


def test_report_json_matches_the_metrics(bags, tmp_path, capsys):
    bag = bags['example1_proposed']
    assert report_main([str(bag), '--json', '--out', str(tmp_path / 'fig'), '--band', '0.5']) == 0
    d = json.loads(capsys.readouterr().out)
    expected = run_metrics(load_run(bag), band=0.5, start=5.0).to_dict()
    assert d['settling_time'] == expected['settling_time'] and d['max_ote'] == expected['max_ote']
    assert d['tau_peak'] == expected['tau_peak'] and d['steady_complete'] is False
    assert list(d['theta_hat_final']) == ['a1', 'a2', 'a3'] and d['model'] == 'two_link'
    assert d['wall']['steps'] == 300
    assert sorted(Path(p).name for p in d['figures'].values()) == sorted(PNGS)
    assert all(Path(p).parent == tmp_path / 'fig' and Path(p).exists()
               for p in d['figures'].values())


def test_compare_table_json_and_overlay(bags, tmp_path, capsys):
    paths = [str(bags['example1_proposed']), str(bags['example1_baseline_case3'])]
    assert main(['compare', *paths, '--out', str(tmp_path / 'cmp'), '--start', '0.1']) == 0
    out = capsys.readouterr().out
    assert 'example1_proposed' in out and 'example1_baseline_case3' in out
    assert 'baseline case III' in out
    rms = {name: run_metrics(load_run(bag), start=0.1).steady_rms for name, bag in bags.items()}
    assert f'lowest steady RMS OTE: {min(rms, key=rms.get)}' in out, (rms, out)
    assert (tmp_path / 'cmp' / 'ote_compare.png').stat().st_size > 1000
    assert main(['compare', *paths, '--out', str(tmp_path / 'cmp'), '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert [r['name'] for r in d['runs']] == ['example1_proposed', 'example1_baseline_case3']
    assert d['lowest_steady_rms'] is None  # 0.3 s runs never reach the default window t >= 5 s
    assert verdict('Example 1', [load(p) for p in paths],
                   5.0).startswith('**No run of Example 1 reaches')


# One run per example, a proposed and a baseline one, stand for the paper's eight in the default
# suite: the same code draws and reports every run. `make test-slow` reproduces all eight.
RUN_SETS = {'one_per_example': {'Example 1': ('example1_proposed',),
                                'Example 2': ('example2_baseline_case3',)},
            'paper': EXAMPLES}


@pytest.mark.parametrize('run_set', ['one_per_example',
                                     pytest.param('paper', marks=pytest.mark.slow)])
def test_reproduce_writes_a_report_whose_figures_exist(run_set, tmp_path, capfd, monkeypatch):
    examples = RUN_SETS[run_set]
    names = [name for runs in examples.values() for name in runs]
    monkeypatch.setitem(report.RUN_SETS, 'paper', examples)  # what --runs paper runs
    out = tmp_path / 'reproduce'
    assert main(['reproduce', '--out', str(out), '--duration', '0.3', '--start', '0.1']) == 0
    captured = capfd.readouterr()  # fd-level: the EventsExecutor needs a real stderr
    total = len(names)
    assert f'run {total} of {total} {names[-1]}' in captured.err and '100.0 %' in captured.err
    text = (out / 'report.md').read_text()
    for name in names:
        assert f'`{name}`' in text and (out / 'bags' / name / 'metadata.yaml').exists()
    for example in ('Example 1', 'Example 2'):
        assert f'**Lowest steady-state RMS OTE in {example}: `example' in text
    links = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', text)
    assert len(links) == 2 + total * len(PNGS)
    for link in links:
        assert not Path(link).is_absolute() and (out / link).stat().st_size > 1000, link
    assert text.count('<details><summary>Configuration') == total and 'ros__parameters' in text
    assert 'overridden to 0.3 s' in text and 'steps/s' in text


def test_reproduce_runs_the_papers_eight_runs_by_default(tmp_path, capsys, monkeypatch):
    """Without --runs, every run of PAPER_RUNS from the package's config files, in order."""
    asked = []

    def run_graph(params_file, overrides, *, output, **_):
        asked.append((Path(params_file), overrides, Path(output)))
        return SimpleNamespace(fault='not run here', summary=lambda: 'not run')
    monkeypatch.setattr('arm_ftc.runner.run_graph', run_graph)
    out = tmp_path / 'reproduce'
    assert main(['reproduce', '--out', str(out), '--duration', '0.3']) == 1  # every run failed
    config = report.config_directory()
    assert asked == [(config / f'{name}.yaml', {'duration': 0.3}, out / 'bags' / name)
                     for name in PAPER_RUNS]
    assert len(PAPER_RUNS) == 8 and all(path.is_file() for path, *_ in asked)
    err = capsys.readouterr().err
    assert 'run 8 of 8 example2_baseline_case3' in err
    text = (out / 'report.md').read_text()
    assert text.count('not run here; not analysed') == 8
    assert all(f'`{name}`: not run here' in text for name in PAPER_RUNS)


# ------------------------------------------------------------------------------ errors
def _error_lines(capsys):
    captured = capsys.readouterr()
    return captured.err.strip().splitlines()


def test_paths_that_are_not_arm_ftc_bags_exit_2_with_one_line(tmp_path, capsys, bags):
    from arm_ftc.bag.writer import BagWriter
    (tmp_path / 'note.txt').write_text('not a bag\n')
    (tmp_path / 'empty').mkdir()
    with BagWriter(tmp_path / 'foreign'):
        pass  # a valid rosbag2 MCAP bag without the arm_ftc parameter record
    cases = {str(tmp_path / 'missing'): 'no such file',
             str(tmp_path / 'note.txt'): 'not a readable MCAP',
             str(tmp_path / 'empty'): 'not a bag',
             str(tmp_path / 'foreign'): 'not a bag recorded by arm_ftc'}
    for path, message in cases.items():
        assert main(['report', path]) == 2
        lines = _error_lines(capsys)
        assert len(lines) == 1 and lines[0].startswith(
            'arm-ftc report: ') and message in lines[0], lines
    assert main(['compare', str(bags['example1_proposed']), str(tmp_path / 'note.txt')]) == 2
    assert len(_error_lines(capsys)) == 1


def test_ros2_run_style_entry_point_exit_status(tmp_path, capsys, monkeypatch):
    """The console script's function reads sys.argv; its value is the exit status."""
    monkeypatch.setattr(sys, 'argv', ['report', str(tmp_path / 'nothing')])
    assert report_main() == 2
    captured = capsys.readouterr()
    assert captured.out == '' and captured.err.strip().splitlines() == [
        f"arm-ftc report: {tmp_path / 'nothing'}: no such file or directory"]


def test_ote_units_say_rad_m_or_both():
    from arm_ftc.analysis.metrics import ote_unit
    assert ote_unit([]) == ote_unit(['rad', 'rad']) == 'rad'
    assert ote_unit(['m']) == 'm'
    assert ote_unit(['rad', 'm', 'rad']) == 'rad and m'
    m = run_metrics(synthetic([0.5, 0.4, 0.3]), joint_units=['rad', 'm'],
                    joint_names=['shoulder', 'slide'])
    assert m.ote_unit == 'rad and m'
    text = format_run(m)
    assert 'max OTE (whole run)' in text and '0.5 rad and m' in text
    assert 'OTE mixes rad and m: slide is prismatic (m)' in text


def test_a_short_loop_prints_the_fitted_window(config_path, capsys):
    assert main(['loop', '--params-file', config_path('example1_proposed'),
                 '--duration', '0.2']) == 0
    out = capsys.readouterr().out
    assert 'RMS OTE after 0.0995 s ' in out and 'nan' not in out  # t <= 0.199

"""Parameter studies (`arm_ftc.study`): study files, expansion, engines, failures, resume."""
import argparse
import csv
import json
import math

from arm_ftc.core.models import make_model
from arm_ftc.parameters import from_parameter_file, load_config, resolve
from arm_ftc.study import add_study_parser, cmd_study, expand, load_study, run_study
from arm_ftc.study.spec import StudyError
from conftest import CONFIG
import numpy as np
import pytest
import yaml

STUDIES = CONFIG / 'studies'
EXAMPLE1_START = [1.350884841043611, -1.6336281798666925]
WALL_CLOCK_COLUMNS = {'wall_time_s', 'total_wall_s', 'steps_per_second', 'host',
                      'real_time_factor'}


def write_study(folder, name, document):
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def read_table(path):
    with open(path, newline='') as stream:
        return list(csv.DictReader(stream))


def run_parameters(out, row):
    return load_config(out / row['params_file'])


# ------------------------------------------------------------------------------ study files
EXPECTED_RUNS = {'backlash_example1': 18, 'backlash_example2': 18, 'model_error_example1': 22,
                 'model_error_example2': 22, 'control_period_example1': 10,
                 'control_period_example2': 10, 'monte_carlo_example1': 256,
                 'mujoco_damping_example1': 12, 'mujoco_frictionloss_example1': 12,
                 'mujoco_armature_example1': 12}


def test_every_shipped_study_is_listed():
    assert sorted(p.stem for p in STUDIES.glob('*.yaml')) == sorted(EXPECTED_RUNS)


@pytest.mark.parametrize('name', sorted(EXPECTED_RUNS))
def test_shipped_study_parses_and_expands(name):
    study = load_study(STUDIES / f'{name}.yaml')
    runs = expand(study)
    assert len(runs) == EXPECTED_RUNS[name]
    assert [r.index for r in runs] == list(range(len(runs)))
    assert not [r.error for r in runs if r.error]
    example = 'example1' if name.endswith('example1') else 'example2'
    # Example 2's step-size study compares with case III, the baseline that beats the proposed
    # controller at 1 ms; the others with case I.
    case = 'baseline_case3' if name == 'control_period_example2' else 'baseline_case1'
    # The MuJoCo plant's studies compare with case III too, the best baseline of Example 1.
    cases = {case, 'baseline_case3'} if name.startswith('mujoco') else {case}
    assert set(study.controllers) == {'proposed', *cases}
    baselines = {c: load_config(CONFIG / f'{example}_{c}.yaml') for c in cases}
    for run in runs:
        config = resolve(yaml_to_given(run.params_yaml))
        assert config['duration'] == 20.0  # the paper's
        if run.controller in cases:  # exactly the paper's gains of that baseline case
            for gain in ('k1', 'k2', 'phi1', 'phi2', 'kappa1'):
                assert config[f'controller.{gain}'] == baselines[run.controller][
                    f'controller.{gain}']
        else:
            assert config['controller.phi1'] > 0
    if name.startswith('backlash'):
        rights = sorted({r.point['plant.backlash.right'] for r in runs})
        assert rights[0] == 0.01 and rights[-1] == 4.0  # Sr > 0 per the schema: 0.01, not 0
        for run in runs:
            config = resolve(yaml_to_given(run.params_yaml))
            np.testing.assert_array_equal(config['plant.backlash.left'],
                                          -config['plant.backlash.right'])
            assert np.all(config['plant.backlash.right'] == run.point['plant.backlash.right'])
    if name.startswith('model_error'):
        errors = [r.point['model_error'] for r in runs[::2]]
        assert errors[0] == -0.5 and errors[-1] == 0.5 and 0.0 in errors
        theta = make_model('two_link' if example == 'example1' else 'puma560').theta
        for run in runs:
            config = resolve(yaml_to_given(run.params_yaml))
            np.testing.assert_allclose(config['controller.initial_estimate'],
                                       (1 + run.point['model_error']) * theta, rtol=1e-15)
    if name.startswith('mujoco'):
        joint = name.split('_')[1]  # damping, frictionloss, armature
        assert {r.point[f'plant.mujoco.{joint}'] for r in runs} >= {0.0}
        for run in runs:
            config = resolve(yaml_to_given(run.params_yaml))
            assert config['plant.engine'] == 'mujoco'
            assert np.all(config[f'plant.mujoco.{joint}'] == run.point[f'plant.mujoco.{joint}'])
    if name.startswith('control_period'):
        assert sorted({r.point['control_period'] for r in runs}) == [
                      0.00025, 0.0005, 0.001, 0.002, 0.004]


def yaml_to_given(text):
    return from_parameter_file(text)


def test_duration_override_applies_to_every_run():
    runs = expand(load_study(STUDIES / 'backlash_example1.yaml', duration=0.5))
    assert {resolve(yaml_to_given(r.params_yaml))['duration'] for r in runs} == {0.5}
    full = expand(load_study(STUDIES / 'backlash_example1.yaml'))
    assert runs[0].key != full[0].key  # a stored 20 s run is not taken for a 0.5 s one


# ------------------------------------------------------------------------------ expansion
def test_grid_ties_broadcast_and_controllers(tmp_path):
    path = write_study(tmp_path, 'grid', {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'controllers': {'proposed': {},
                        'case3': {'from': str(CONFIG / 'example1_baseline_case3.yaml')},
                        'tuned': {'controller': {'k1': 12.0}}},
        'set': {'command_filter.r1': 40.0},
        'vary': {'plant.backlash.right': {'linspace': [0.5, 1.5, 3]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -2.0,
                                         'offset': 0.1},
                 'command_filter': {'discretisation': {'values': ['explicit', 'implicit']}},
                 'plant.substeps': {'values': [1.0, 2.0]}},
    })
    runs = expand(load_study(path))
    assert len(runs) == 3 * 2 * 2 * 3
    first = runs[0]
    assert first.point == {'plant.backlash.right': 0.5, 'plant.backlash.left': -0.9,
                           'command_filter.discretisation': 'explicit', 'plant.substeps': 1.0}
    # the last axis varies fastest, after the controllers
    assert runs[3].point['plant.substeps'] == 2.0
    assert [r.controller for r in runs[:3]] == ['proposed', 'case3', 'tuned']
    by_controller = {r.controller: resolve(r.given) for r in runs[:3]}
    case3, tuned = by_controller['case3'], by_controller['tuned']
    assert case3['controller.k1'] == 20.0 and case3['controller.phi1'] == 0.0
    assert tuned['controller.k1'] == 12.0 and tuned['controller.phi1'] == 10.0
    for config in by_controller.values():
        assert config['command_filter.r1'].tolist() == [40.0, 40.0]  # a scalar, every joint
        assert config['plant.backlash.left'].tolist() == [-0.9, -0.9]
        assert config['plant.substeps'] == 1 and isinstance(config['plant.substeps'], int)


def test_random_draws_are_seeded(tmp_path):
    def draws(seed):
        path = write_study(tmp_path, f'random{seed}', {
            'base': str(CONFIG / 'example1_proposed.yaml'),
            'vary': {'command_filter.r1': {'uniform': [20.0, 40.0], 'size': 2},
                     'command_filter.r2': {'same_as': 'command_filter.r1'},
                     'model_error': {'normal': [0.0, 0.1]},
                     'control_period': {'values': [0.001, 0.002]}},
            'random': {'samples': 4, 'seed': seed}})
        return expand(load_study(path))
    first, again, other = draws(7), draws(7), draws(8)
    assert len(first) == 2 * 4
    assert [r.point for r in first] == [r.point for r in again]
    assert [r.point for r in first] != [r.point for r in other]
    # the same draws per grid point
    assert first[0].point['command_filter.r1'] == first[4].point['command_filter.r1']
    for run in first:
        assert all(20.0 <= v <= 40.0 for v in run.point['command_filter.r1'])
        assert run.point['command_filter.r2'] == run.point['command_filter.r1']


def test_model_error_sets_the_initial_estimate_from_the_true_theta(tmp_path):
    path = write_study(tmp_path, 'error', {'base': str(CONFIG / 'example2_proposed.yaml'),
                                           'vary': {'model_error': {'values': [-0.5, 0.0, 0.25]}}})
    theta = make_model('puma560').theta
    for run, e in zip(expand(load_study(path)), (-0.5, 0.0, 0.25)):
        np.testing.assert_allclose(resolve(run.given)['controller.initial_estimate'],
                                   (1 + e) * theta, rtol=1e-15)


@pytest.mark.parametrize('document, message', [
    ({'vary': {'plant.backlash.rigth': {'values': [1.0]}}}, "did you mean 'plant.backlash.right'"),
    ({'vary': {'plant.backlash.left': {'same_as': 'plant.backlash.right'}}},
     'not a varied parameter'),
    ({'vary': {'duration': {'values': [1.0]}}, 'set': {'duration': 2.0}}, 'set and vary both'),
    ({'vary': {'model_error': {'values': [0.1]}},
      'set': {'controller.initial_estimate': [1.0, 1.0, 1.0]}}, 'not both'),
    ({'vary': {'recorder.output': {'values': ['x']}}}, 'set by the study runner'),
    ({'vary': {'duration': {'uniform': [1.0, 2.0]}}}, 'samples'),
    ({'vary': {'duration': {'linspace': [1.0, 2.0]}}}, '[start, stop, count]'),
    ({'vray': {}}, "did you mean 'vary'"),
])
def test_malformed_study_is_one_clear_error(tmp_path, document, message):
    path = write_study(tmp_path, 'bad', dict(
        {'base': str(CONFIG / 'example1_proposed.yaml')}, **document))
    with pytest.raises(StudyError, match=None) as error:
        expand(load_study(path))
    assert message in str(error.value)


def test_base_is_found_relative_to_the_study_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    study = load_study(STUDIES / 'backlash_example1.yaml')
    assert study.base == (CONFIG / 'example1_proposed.yaml').resolve()
    with pytest.raises(StudyError, match='not found'):
        load_study(write_study(tmp_path, 'missing', {'base': 'nowhere.yaml'}))


# ------------------------------------------------------------------------------ running
def small_study(folder):
    return write_study(folder, 'small', {
        'name': 'small',
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'controllers': {'proposed': {},
                        'baseline_case1': {'controller.phi1': 0.0, 'controller.phi2': 0.0,
                                           'controller.kappa1': 0.0}},
        'vary': {'plant.backlash.right': {'values': [0.5, 2.0]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -1.0}},
        'set': {'duration': 0.3},
        'metrics': {'start': 0.2},
    })


def test_engines_and_worker_counts_give_identical_tables(tmp_path):
    """One local worker, its runs in order, and two Dask workers write the same table."""
    path = small_study(tmp_path)
    outcomes = {
        'local1': run_study(path, tmp_path / 'local1', engine='local', workers=1, progress=None,
                            keep_bags=True),
        'dask': run_study(path, tmp_path / 'dask', engine='dask', workers=2, progress=None),
    }
    tables = {name: (outcome.out / 'results.csv').read_bytes()
              for name, outcome in outcomes.items()}
    assert tables['local1'] == tables['dask']
    for outcome in outcomes.values():
        assert outcome.executed == 4 and outcome.counts == {'ok': 4} and not outcome.interrupted
    rows = read_table(tmp_path / 'local1' / 'results.csv')
    assert [int(r['run']) for r in rows] == [0, 1, 2, 3]
    assert not WALL_CLOCK_COLUMNS & set(rows[0])
    assert [r['controller'] for r in rows] == ['proposed', 'baseline_case1'] * 2
    for row in rows:
        assert row['status'] == 'ok' and row['reason'] == ''
        assert float(row['plant.backlash.left']) == -float(row['plant.backlash.right'])
        assert int(row['steps']) == 300 and math.isfinite(float(row['steady_rms']))
        config = run_parameters(tmp_path / 'local1', row)
        assert config['plant.backlash.right'].tolist() == [float(row['plant.backlash.right'])] * 2
    # the baseline's peak torque differs from the proposed one's: the controllers really differ
    assert rows[0]['peak_tau'] != rows[1]['peak_tau']
    timings = read_table(tmp_path / 'local1' / 'timings.csv')
    assert len(timings) == 4 and all(float(t['wall_time_s']) > 0 for t in timings)
    assert (tmp_path / 'local1' / 'report.md').read_text().count('| ok |') == 4
    assert (tmp_path / 'local1' / 'figures' / 'plant.backlash.right.png').stat().st_size > 10_000
    assert len(list((tmp_path / 'local1' / 'bags').glob('*/metadata.yaml'))) == 4
    assert not (tmp_path / 'dask' / 'bags').exists()


def failing_study(folder):
    """
    Write a study with a run that diverges and runs that break the schema.

    Example 2 from Example 1's start diverges after about 0.22 s; Sr < 0 breaks the schema.
    """
    return write_study(folder, 'failing', {
        'base': str(CONFIG / 'example2_proposed.yaml'),
        'vary': {'plant.initial_position': {'values': [[0.0, 2.0], EXAMPLE1_START]},
                 'plant.backlash.right': {'values': [1.0, -1.0]}},
        'set': {'duration': 0.3},
        'metrics': {'start': 0.2},
    })


def test_failed_runs_are_rows_and_a_study_resumes(tmp_path):
    path, out = failing_study(tmp_path), tmp_path / 'out'
    first = run_study(path, out, workers=2, progress=None)
    assert first.executed == 2 and first.reused == 0 and not first.interrupted
    rows = {int(r['run']): r for r in read_table(out / 'results.csv')}
    assert [rows[i]['status'] for i in range(4)] == ['ok', 'invalid', 'fault', 'invalid'], \
        [rows[i]['reason'] for i in range(4)]
    assert 'plant.backlash.right' in rows[1]['reason'] and 'must be > 0' in rows[1]['reason']
    assert 'out-of-bounds plant state' in rows[2]['reason']
    # it diverged, and its metrics up to then are kept
    assert 0.1 <= float(rows[2]['end_time']) <= 0.25
    assert json.loads(rows[2]['plant.initial_position']) == EXAMPLE1_START
    assert 'fault' in (out / 'report.md').read_text()
    table = (out / 'results.csv').read_bytes()

    again = run_study(path, out, workers=2, progress=None)
    assert again.executed == 0 and again.reused == 2
    assert (out / 'results.csv').read_bytes() == table

    (out / 'runs' / '0000.json').unlink()  # as if the study had been stopped before run 0 ended
    resumed = run_study(path, out, workers=2, progress=None)
    assert resumed.executed == 1 and resumed.reused == 1
    assert (out / 'results.csv').read_bytes() == table

    retried = run_study(path, out, workers=2, progress=None, retry_failed=True)
    assert retried.executed == 1 and retried.reused == 1  # the fault again, not the ok run
    assert (out / 'results.csv').read_bytes() == table


def test_a_run_past_its_timeout_is_a_row(tmp_path):
    path = write_study(tmp_path, 'slow', {'base': str(CONFIG / 'example1_proposed.yaml'),
                                          'set': {'duration': 60.0}, 'timeout': 2.5})
    outcome = run_study(path, tmp_path / 'out', progress=None)
    (row,) = read_table(tmp_path / 'out' / 'results.csv')
    assert row['status'] == 'timeout' and '2.5 s' in row['reason']
    assert outcome.counts == {'timeout': 1}


def test_cli_dry_run_lists_the_runs(capsys):
    parser = argparse.ArgumentParser()
    add_study_parser(parser.add_subparsers(dest='command'))
    args = parser.parse_args(
        ['study', str(STUDIES / 'model_error_example1.yaml'), '--dry-run', '--duration', '1'])
    assert args.func is not None and cmd_study(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 22 and 'model_error=-0.5' in lines[0] and 'baseline_case1' in lines[1]
    args = parser.parse_args(['study', str(STUDIES / 'model_error_example1.yaml'),
                              '--address', 'tcp://x:1', '--engine', 'local'])
    with pytest.raises(StudyError, match='--address'):
        cmd_study(args)

"""Parameter studies (`arm_ftc.study`): study files, expansion, engines, failures, resume."""
import argparse
from concurrent.futures import Future
import copy
import csv
import json
import math
import os
from pathlib import Path
import shutil
import sys

from arm_ftc.core.models import make_model
from arm_ftc.parameters import flatten, from_parameter_file, load_config, resolve
from arm_ftc.study import add_study_parser, cmd_study, expand, load_study, run_study
from arm_ftc.study.execute import execute, run_task
from arm_ftc.study.spec import points, StudyError
from conftest import CONFIG
import numpy as np
import pytest
from studies import two_run_study, write_study
import yaml

STUDIES = CONFIG / 'studies'
EXAMPLE1_START = [1.350884841043611, -1.6336281798666925]
WALL_CLOCK_COLUMNS = {'wall_time_s', 'total_wall_s', 'steps_per_second', 'host',
                      'real_time_factor'}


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


def sample_of(study):
    """Return the runs of the first, middle and last points of a study, every controller's."""
    width = len(study.controllers)
    last = len(points(study)) - 1
    return sorted({p * width + c for p in (0, last // 2, last) for c in range(width)})


@pytest.mark.parametrize('name', sorted(EXPECTED_RUNS))
def test_shipped_study_parses_and_expands(name):
    """
    Every shipped study: its run count, its axes' values, and a sample of its runs resolved.

    The runs of the first, middle and last points are resolved and checked; every run is in
    test_every_run_of_every_shipped_study (slow).
    """
    study = load_study(STUDIES / f'{name}.yaml')
    every = points(study)
    assert len(every) * len(study.controllers) == EXPECTED_RUNS[name]
    only = sample_of(study)
    runs = expand(study, only)
    assert [r.index for r in runs] == only
    check_shipped_runs(name, study, runs)
    if name.startswith('backlash'):
        rights = sorted({p['plant.backlash.right'] for p in every})
        assert rights[0] == 0.01 and rights[-1] == 4.0  # Sr > 0 per the schema: 0.01, not 0
        assert all(p['plant.backlash.left'] == -p['plant.backlash.right'] for p in every)
    if name.startswith('model_error'):
        errors = [p['model_error'] for p in every]
        assert errors[0] == -0.5 and errors[-1] == 0.5 and 0.0 in errors
    if name.startswith('mujoco'):
        joint = name.split('_')[1]  # damping, frictionloss, armature
        assert {p[f'plant.mujoco.{joint}'] for p in every} >= {0.0}
        assert all(p[f'plant.mujoco.{joint}'] >= 0.0 for p in every)
    if name.startswith('control_period'):
        assert sorted({p['control_period'] for p in every}) == [
                      0.00025, 0.0005, 0.001, 0.002, 0.004]
    if name == 'monte_carlo_example1':  # every draw in its range
        for point in every:
            assert 0.1 <= point['plant.backlash.right'] <= 2.0
            # a tie's value is rounded to 12 digits, to read as typed
            assert point['plant.backlash.left'] == pytest.approx(-point['plant.backlash.right'],
                                                                 rel=1e-11)
            assert len(point['model_error']) == 3
            assert all(-0.5 <= e <= 0.5 for e in point['model_error'])


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(EXPECTED_RUNS))
def test_every_run_of_every_shipped_study(name):
    """The full sweep of the sample above: every run of every shipped study resolved."""
    study = load_study(STUDIES / f'{name}.yaml')
    runs = expand(study)
    assert [r.index for r in runs] == list(range(EXPECTED_RUNS[name]))
    check_shipped_runs(name, study, runs)


def check_shipped_runs(name, study, runs):
    """Check the resolved parameter files of `runs` of the shipped study `name`."""
    assert not [r.error for r in runs if r.error]
    example = 'example1' if name.endswith('example1') else 'example2'
    # Example 2's step-size study compares with case III, the baseline that beats the proposed
    # controller at 1 ms; the others with case I.
    case = 'baseline_case3' if name == 'control_period_example2' else 'baseline_case1'
    # The MuJoCo plant's studies compare with case III too, the best baseline of Example 1.
    cases = {case, 'baseline_case3'} if name.startswith('mujoco') else {case}
    assert set(study.controllers) == {'proposed', *cases}
    assert {r.controller for r in runs} == set(study.controllers)
    baselines = {c: load_config(CONFIG / f'{example}_{c}.yaml') for c in cases}
    assert yaml_to_given(runs[0].params_yaml) == from_parameter_file(runs[0].params_yaml)
    # a run's file holds its resolved parameters: read back, not resolved again
    files = [{k: np.asarray(v) if isinstance(v, list) else v
              for k, v in yaml_to_given(run.params_yaml).items()} for run in runs]
    for run, values in zip(runs, files):
        assert values['duration'] == 20.0  # the paper's
        if run.controller in cases:  # exactly the paper's gains of that baseline case
            for gain in ('k1', 'k2', 'phi1', 'phi2', 'kappa1'):
                np.testing.assert_array_equal(values[f'controller.{gain}'],
                                              baselines[run.controller][f'controller.{gain}'])
        else:
            assert np.all(values['controller.phi1'] > 0)
        for varied, value in run.point.items():  # each varied value in the run's file
            if varied == 'model_error':
                theta = make_model(values['model']).theta
                np.testing.assert_allclose(values['controller.initial_estimate'],
                                           (1 + np.asarray(value)) * theta, rtol=1e-15)
            else:
                assert np.all(values[varied] == value), varied
    if name.startswith('backlash'):
        for values in files:
            np.testing.assert_array_equal(values['plant.backlash.left'],
                                          -values['plant.backlash.right'])
    if name.startswith('mujoco'):
        assert all(values['plant.engine'] == 'mujoco' for values in files)


def yaml_to_given(text):
    """Read a run's parameter file as `from_parameter_file` does, with libyaml's parser."""
    loaded = yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
    return dict(flatten(loaded['/**']['ros__parameters']))


def test_duration_override_applies_to_every_run():
    runs = expand(load_study(STUDIES / 'control_period_example1.yaml', duration=0.5))
    assert len(runs) == 10
    assert {resolve(yaml_to_given(r.params_yaml))['duration'] for r in runs} == {0.5}
    full = expand(load_study(STUDIES / 'control_period_example1.yaml'), only=[0])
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
    study = load_study(path)
    assert len(points(study)) * len(study.controllers) == 3 * 2 * 2 * 3
    runs = expand(study, only=range(4))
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
        return points(load_study(path))  # the points of the runs, in run order (one controller)
    first, again, other = draws(7), draws(7), draws(8)
    assert len(first) == 2 * 4
    assert first == again
    assert first != other
    # the same draws per grid point
    assert first[0]['command_filter.r1'] == first[4]['command_filter.r1']
    for point in first:
        assert all(20.0 <= v <= 40.0 for v in point['command_filter.r1'])
        assert point['command_filter.r2'] == point['command_filter.r1']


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
def tiny_study(folder):
    """Two runs of 0.2 s: both controllers at one random backlash, Sl = -Sr."""
    return two_run_study(folder, 'tiny', duration=0.2, start=0.1)


def test_engines_and_worker_counts_give_identical_tables(tmp_path):
    """
    One local worker, its runs in order, and Dask write the same table, to the byte.

    The batch engine's table is theirs within 1e-9 (the same columns), and the same on one local
    worker and on two of Dask's, whatever order its batches end in (its check of a sample
    against graphs is the next test's).
    Dask's workers here are two threads of a LocalCluster given by its address
    (a graph's run is a process of its own either way; the LocalCluster `--engine dask` starts
    without an address is test_dask_without_an_address_starts_a_local_cluster's).
    """
    from distributed import LocalCluster
    path = tiny_study(tmp_path)
    local = run_study(path, tmp_path / 'local1', engine='local', workers=1, progress=None,
                      keep_bags=True, report=False)
    batch = run_study(path, tmp_path / 'batch', engine='batch', workers=1, check=0,
                      batch_size=1, progress=None)
    # Dask makes run 1 again, in a copy of local1's OUT that lost it: a resume on another
    # graph engine, which must give the same row, to the byte
    shutil.copytree(tmp_path / 'local1', tmp_path / 'dask', ignore=shutil.ignore_patterns('bags'))
    for stale in ('runs/0001.json', 'runs/0001.yaml', 'results.csv'):
        (tmp_path / 'dask' / stale).unlink()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        dask = run_study(path, tmp_path / 'dask', engine='dask',
                         address=cluster.scheduler_address, progress=None, report=False)
        dask_batch = run_study(path, tmp_path / 'dask-batch', engine='dask-batch',
                               address=cluster.scheduler_address, check=0, batch_size=1,
                               progress=None, report=False)
    tables = {name: (outcome.out / 'results.csv').read_bytes() for name, outcome in
              {'local1': local, 'dask': dask, 'batch': batch, 'dask-batch': dask_batch}.items()}
    for outcome in (local, batch, dask_batch):
        assert outcome.executed == 2 and outcome.counts == {'ok': 2} and not outcome.interrupted
    assert (dask.executed, dask.reused, dask.counts) == (1, 1, {'ok': 2})
    assert '2 worker threads' in dask.engine

    # the graph engines: the same table to the byte
    assert tables['local1'] == tables['dask']
    rows = read_table(tmp_path / 'local1' / 'results.csv')
    assert [int(r['run']) for r in rows] == [0, 1]
    assert not WALL_CLOCK_COLUMNS & set(rows[0])
    assert [r['controller'] for r in rows] == ['proposed', 'baseline_case1']
    for row in rows:
        assert row['status'] == 'ok' and row['reason'] == ''
        right = float(row['plant.backlash.right'])
        assert 0.5 <= right <= 2.0 and row['plant.backlash.right'] == rows[0][
            'plant.backlash.right']  # one draw, both controllers
        # a tie's value is rounded to 12 digits, to read as typed
        assert float(row['plant.backlash.left']) == pytest.approx(-right, rel=1e-11)
        assert int(row['steps']) == 200 and math.isfinite(float(row['steady_rms']))
        config = run_parameters(tmp_path / 'local1', row)
        assert config['plant.backlash.right'].tolist() == [right] * 2
    # the baseline's peak torque differs from the proposed one's: the controllers really differ
    assert rows[0]['peak_tau'] != rows[1]['peak_tau']
    timings = read_table(tmp_path / 'local1' / 'timings.csv')
    assert len(timings) == 2 and all(float(t['wall_time_s']) > 0 for t in timings)
    assert len(list((tmp_path / 'local1' / 'bags').glob('*/metadata.yaml'))) == 2
    assert not (tmp_path / 'dask' / 'bags').exists()

    # the batch engines: the graphs' values within 1e-9, the same batches on Dask to the byte
    mine, theirs = (list(csv.reader(t.decode().splitlines()))
                    for t in (tables['batch'], tables['local1']))
    assert mine[0] == theirs[0]
    for a_row, b_row in zip(mine[1:], theirs[1:], strict=True):
        for name, a, b in zip(mine[0], a_row, b_row, strict=True):
            try:
                assert float(a) == pytest.approx(float(b), rel=1e-9, abs=1e-12), name
            except ValueError:
                assert a == b, name
    assert tables['batch'] == tables['dask-batch']
    assert '2 batches' in dask_batch.engine and 'Dask' in dask_batch.engine

    # the report (the same for every engine), with a Monte Carlo's summary and bands
    report = (tmp_path / 'batch' / 'report.md').read_text()
    assert report.count('| ok |') == 2
    assert 'Monte Carlo summary' in report and 'ote_bands.png' in report
    for figure in ('plant.backlash.right.png', 'ote_bands.png'):
        assert (tmp_path / 'batch' / 'figures' / figure).stat().st_size > 10_000
    summary = read_table(tmp_path / 'batch' / 'summary.csv')
    assert list(summary[0])[:3] == ['controller', 'metric', 'ok_runs'] and len(summary) == 10
    # done once: started again, nothing runs
    again = run_study(path, tmp_path / 'batch', engine='batch', check=2, batch_size=1,
                      progress=None, report=False)
    assert again.executed == 0 and again.reused == 2 and again.check == []


def test_dask_without_an_address_starts_a_local_cluster():
    """`--engine dask` without --address: a LocalCluster of worker processes, closed after."""
    from arm_ftc.study.engine import DaskEngine
    engine = DaskEngine(workers=1)
    try:
        assert engine.description == 'Dask LocalCluster, 1 worker process'
        assert engine.submit(-3, abs).result(timeout=60) == 3
        (pid,) = engine.client.run(os.getpid).values()  # its one worker, a process of its own
        assert pid != os.getpid()
    finally:
        engine.close()
    assert engine.cluster.status.name == 'closed'


class InProcessEngine:
    """
    An engine that makes each run and each batch in this process, not in processes of its own.

    A run is `execute.execute` in a folder of its own, a batch `batch.run_batch`. For the
    study's own logic (which runs it makes, keeps and writes); the engines and the runs'
    processes are tested above. `made` lists the runs it was given (a batch's in a list). A run
    made once (the same key) is not made again: its first result is served, since a run's row
    is the same every time it is made (the engines' test shows it, to the byte).
    """

    description = 'this process'

    def __init__(self, folder, made_before):
        self.folder, self.made, self.made_before = folder, [], made_before

    def submit(self, task, function=None):
        if function is not None and function is not run_task:  # a batch (`batch.run_batch`)
            future = Future()
            future.set_result(function(task))
            self.made.append([run['index'] for run in task['runs']])
            return future
        self.made.append(task['index'])
        if task['key'] not in self.made_before:
            folder = self.folder / f"{task['index']}"
            folder.mkdir(parents=True)
            cwd = os.getcwd()
            os.chdir(folder)
            try:
                result = execute(task)
            finally:
                os.chdir(cwd)
            self.made_before[task['key']] = dict(result, index=task['index'], key=task['key'])
        future = Future()
        future.set_result(copy.deepcopy(self.made_before[task['key']]))
        return future

    def stop(self):
        pass

    def close(self):
        pass


@pytest.fixture
def in_process(tmp_path, monkeypatch):
    """Make the engines' runs and batches in this process; return the engines opened."""
    from arm_ftc.study import engine
    opened, made_before = [], {}

    def open_engine(name='local', workers=None, address=None):
        opened.append(InProcessEngine(tmp_path / 'engines' / f'{len(opened)}', made_before))
        return opened[-1]
    monkeypatch.setattr(engine, 'open_engine', open_engine)
    return opened


def test_a_batch_study_checks_a_sample_against_its_graphs(tmp_path, in_process, monkeypatch):
    """The sample's graphs agree with the batch (OUT/check.csv); on a disagreement none is kept."""
    from arm_ftc.study import run
    path = tiny_study(tmp_path)
    batch = run_study(path, tmp_path / 'out', engine='batch', check=1, batch_size=1,
                      progress=None, report=False)
    assert in_process[-1].made == [0, [0], [1]]  # run 0 as a graph, then the two batches
    assert batch.counts == {'ok': 2}
    (check,) = batch.check
    assert check['ok'] and check['run'] == 0 and 0 <= check['worst_relative'] < 1e-9
    assert (tmp_path / 'out' / 'check.csv').read_text().count('true') == 1

    def compare(row, graph, **where):  # as if the graph's steady RMS were 1e-6 off
        graph = dict(graph, metrics=dict(graph['metrics'],
                                         steady_rms=graph['metrics']['steady_rms'] * 1.000001))
        return compare_(row, graph, **where)
    from arm_ftc.study.batch import compare as compare_
    monkeypatch.setattr('arm_ftc.study.batch.compare', compare)
    with pytest.raises(StudyError) as info:
        run.run_study(path, tmp_path / 'wrong', engine='batch', check=1, batch_size=1,
                      progress=None, report=False)
    assert 'the batch engine disagrees with the graph on run 0: steady_rms' in str(info.value)
    assert not list((tmp_path / 'wrong' / 'runs').iterdir())  # no batch row kept


def test_a_batch_study_holds_rows_not_its_runs(tmp_path, in_process, monkeypatch):
    """Once a run's row is stored, the study keeps its row (scalars, the bins), not its files."""
    from arm_ftc.study import run
    from arm_ftc.study.figures import BINS
    stored, store = [], run._store

    def spy(result, what, *rest):
        stored.append(what[0])
        return store(result, what, *rest)
    monkeypatch.setattr(run, '_store', spy)
    outcome = run_study(tiny_study(tmp_path), tmp_path / 'out', engine='batch', check=0,
                        progress=None, report=False)
    assert outcome.counts == {'ok': 2} and [s.index for s in stored] == [0, 1]
    assert all(s.params_yaml is None and s.given is None for s in stored)
    assert (tmp_path / 'out' / 'runs' / '0001.yaml').read_text().startswith('/**:')
    for row in outcome.rows:
        assert isinstance(row['ote_bins'], np.ndarray) and row['ote_bins'].shape == (BINS,)
        assert all(np.ndim(v) == 0 for v in row['metrics'].values())


def failing_study(folder):
    """
    Write a study with a run that diverges and runs that break the schema.

    Example 2 from Example 1's start diverges after about 0.22 s; Sr < 0 breaks the schema.
    """
    return write_study(folder, 'failing', {
        'base': str(CONFIG / 'example2_proposed.yaml'),
        'controllers': {'proposed': {}, 'negative_backlash': {'plant.backlash.right': -1.0}},
        'vary': {'plant.initial_position': {'values': [[0.0, 2.0], EXAMPLE1_START]}},
        'set': {'duration': 0.3},
        'metrics': {'start': 0.2},
    })


def test_failed_runs_are_rows_and_a_study_resumes(tmp_path, in_process):
    path, out = failing_study(tmp_path), tmp_path / 'out'
    first = run_study(path, out, workers=2, progress=None)
    assert first.executed == 2 and first.reused == 0 and not first.interrupted
    assert in_process[-1].made == [0, 2]  # the invalid runs 1 and 3 never start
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

    again = run_study(path, out, workers=2, progress=None, report=False)
    assert again.executed == 0 and again.reused == 2 and len(in_process) == 1  # nothing to run
    assert (out / 'results.csv').read_bytes() == table

    (out / 'runs' / '0000.json').unlink()  # as if the study had been stopped before run 0 ended
    resumed = run_study(path, out, workers=2, progress=None, report=False)
    assert resumed.executed == 1 and resumed.reused == 1 and in_process[-1].made == [0]
    assert (out / 'results.csv').read_bytes() == table

    retried = run_study(path, out, workers=2, progress=None, retry_failed=True, report=False)
    assert retried.executed == 1 and retried.reused == 1
    assert in_process[-1].made == [2]  # the fault again, not the ok run
    assert (out / 'results.csv').read_bytes() == table


def test_a_resume_after_the_base_file_changed_says_which_runs_it_does_again(tmp_path,
                                                                            in_process):
    """The study file is the same, its base is not: the runs go again, and it says so."""
    import io
    base = tmp_path / 'base.yaml'
    base.write_text((CONFIG / 'example1_proposed.yaml').read_text())
    path = write_study(tmp_path, 'edited', {'base': str(base), 'set': {'duration': 0.05}})
    out = tmp_path / 'out'
    run_study(path, out, progress=None, report=False)
    base.write_text(base.read_text().replace('control_period: 0.001', 'control_period: 0.0005'))
    said = io.StringIO()
    again = run_study(path, out, progress=said, report=False)
    assert again.executed == 1 and again.reused == 0
    assert read_table(out / 'results.csv')[0]['steps'] == '100'
    assert (f'study edited: 1 stored run was made in {out} with other parameters (the base '
            'file, or a file it names, changed since): run again') in said.getvalue()


def test_a_resume_with_other_run_options_is_refused(tmp_path, in_process):
    """An OUT holds the runs of one study file, one --duration and one kind of engine."""
    sys.path.insert(0, str(Path(__file__).parent))
    from run_entry_points import capture, run_case
    path = write_study(tmp_path, 'one', {'base': str(CONFIG / 'example1_proposed.yaml'),
                                         'set': {'duration': 0.2}})
    out = tmp_path / 'out'
    run_study(path, out, duration=0.05, progress=None, report=False)
    assert read_table(out / 'results.csv')[0]['steps'] == '50'

    def study(*options):
        status, _, stderr = capture(lambda: run_case(
            'arm-ftc', ['study', str(path), '--out', str(out), '--quiet', *options]))
        return status, stderr.splitlines()
    refused = (f"{out} holds runs of study 'one' made with %s, not %s: give --restart to "
               'delete them and start over, or another --out')
    graph, batch = ('a graph engine (--engine local or dask)',
                    '--engine batch or dask-batch, --batch-size %d')
    assert study() == (2, ['arm-ftc study: ' + refused % ('--duration 0.05',
                                                          "the study's own duration")])
    assert study('--duration', '0.1') == (
        2, ['arm-ftc study: ' + refused % ('--duration 0.05', '--duration 0.1')])
    assert study('--duration', '0.05', '--engine', 'batch') == (
        2, ['arm-ftc study: ' + refused % (graph, batch % 128)])
    assert len(in_process) == 1  # nothing ran
    # the same options resume
    assert run_study(path, out, duration=0.05, progress=None, report=False).reused == 1
    table = (out / 'results.csv').read_bytes()
    # an OUT of a batch engine is refused to a graph engine, and to another batch size
    (out / 'options.json').write_text(json.dumps(
        {'duration': 0.05, 'engine': 'batch', 'batch_size': 64}))
    for engine, now in (('local', graph), ('dask-batch', batch % 128)):
        with pytest.raises(StudyError) as info:
            run_study(path, out, engine=engine, duration=0.05, progress=None)
        assert str(info.value) == refused % (batch % 64, now)
    # what changes no row changes no study: workers, timeout, check, batch or dask-batch
    assert run_study(path, out, engine='dask-batch', duration=0.05, batch_size=64, workers=1,
                     timeout=5.0, check=0, progress=None, report=False).reused == 1
    # --restart deletes the runs and starts over
    (out / 'runs' / 'stray.json').write_text('{}')
    restarted = run_study(path, out, duration=0.05, restart=True, progress=None, report=False)
    assert restarted.executed == 1 and restarted.reused == 0 and in_process[-1].made == [0]
    assert sorted(p.name for p in (out / 'runs').iterdir()) == ['0000.json', '0000.yaml']
    assert (out / 'results.csv').read_bytes() == table
    assert json.loads((out / 'options.json').read_text())['engine'] == 'graph'


def test_a_run_past_its_timeout_is_a_row(tmp_path):
    path = write_study(tmp_path, 'slow', {'base': str(CONFIG / 'example1_proposed.yaml'),
                                          'set': {'duration': 60.0}, 'timeout': 1.0})
    outcome = run_study(path, tmp_path / 'out', progress=None, report=False)
    (row,) = read_table(tmp_path / 'out' / 'results.csv')
    assert row['status'] == 'timeout' and '1 s' in row['reason']
    assert outcome.counts == {'timeout': 1}


def test_cli_dry_run_lists_the_runs(capsys):
    parser = argparse.ArgumentParser()
    add_study_parser(parser.add_subparsers(dest='command'))
    args = parser.parse_args(
        ['study', str(STUDIES / 'control_period_example1.yaml'), '--dry-run', '--duration', '1'])
    assert args.func is not None and cmd_study(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 10 and 'control_period=0.00025' in lines[0]
    assert 'baseline_case1' in lines[1]
    args = parser.parse_args(['study', str(STUDIES / 'control_period_example1.yaml'),
                              '--address', 'tcp://x:1', '--engine', 'local'])
    with pytest.raises(StudyError, match='--address'):
        cmd_study(args)

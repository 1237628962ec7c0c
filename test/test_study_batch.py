"""
The batch engine: runs as a batch axis of the core loop, against the per-run loop.

Its tables against the graphs' and on Dask are test_study.py's (one study, every engine).
"""
import math
import tracemalloc

from arm_ftc.analysis.metrics import run_metrics
from arm_ftc.blocks import simulate
from arm_ftc.parameters import from_parameter_file, resolve
from arm_ftc.study import expand, load_study, run_study
from arm_ftc.study.batch import compare, plan, run_batch
from arm_ftc.study.execute import flat_metrics
from arm_ftc.study.figures import bands, PERCENTILES, statistics
from arm_ftc.study.run import check_sample
from arm_ftc.study.spec import StudyError
from conftest import CONFIG
import numpy as np
import pytest
from studies import BASELINE, two_run_study, write_study

RTOL = 1e-9


def tasks(study):
    specs = [s for s in expand(study) if not s.error]
    return specs, [{'index': s.index, 'key': s.key, 'params_yaml': s.params_yaml,
                    'name': f'run{s.index}'} for s in specs]


def batch_rows(study, bins=10):
    specs, runs = tasks(study)
    return specs, run_batch({'runs': runs, 'band': study.band, 'start': study.start,
                             'bins': bins})['rows']


def loop_row(spec, study):
    """Return one run's row from the per-run ROS-free loop, as a graph's bag gives it."""
    config = resolve(from_parameter_file(spec.params_yaml))
    trajectory = simulate(config)
    trajectory.signals['psi'] = trajectory.signals['psi'].copy()
    trajectory.signals['psi'][-1] = np.nan  # a bag holds no psi after the last step
    model = config.model
    metrics = run_metrics(trajectory, band=study.band, start=study.start,
                          joint_names=model.joint_names, parameter_names=model.parameter_names,
                          model=config['model'])
    reason = f'plant: {trajectory.stop_reason}' if trajectory.stop_reason else ''
    return ({'status': 'fault' if reason else 'ok', 'reason': reason,
             'metrics': flat_metrics(metrics)}, trajectory)


def assert_rows_equal(batch, loop):
    comparison = compare(batch, loop, index=0, controller='', rtol=RTOL)
    assert comparison['ok'], comparison['detail']
    return comparison['worst_relative']


# ------------------------------------------------------------------------------ equality
@pytest.mark.parametrize('base, extra', [
    ('example1_proposed.yaml', {}),
    ('example2_proposed.yaml', {}),
    ('example2_proposed.yaml', {'command_filter.discretisation': 'implicit'}),
    ('example1_urdf_proposed.yaml', {}),      # Pinocchio, run by run inside the batch
    ('example1_proposed.yaml', 'full Gamma'),  # one controller's Gamma not diagonal
])
def test_a_batch_equals_the_per_run_loop(tmp_path, base, extra):
    """Four runs differing in gains, backlash and model error: each row as its own loop's."""
    baseline = dict(BASELINE, **{'controller.k1': 12.0, 'command_filter.r2': 40.0})
    if extra == 'full Gamma':
        extra = {}
        baseline['controller.adaptation_gain'] = [0.1, 0.02, 0.0, 0.02, 0.1, 0.01, 0.0, 0.01,
                                                  0.1]
    study = load_study(write_study(tmp_path, 'batch', {
        'base': str(CONFIG / base),
        'controllers': {'proposed': {}, 'baseline_case1': baseline},
        'vary': {'plant.backlash.right': {'values': [0.5, 1.5]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -1.0},
                 'model_error': {'uniform': [-0.3, 0.3]}},
        'random': {'samples': 1, 'seed': 4},
        'set': dict({'duration': 0.3 if 'urdf' in base else 0.5}, **extra),
        'metrics': {'start': 0.2},
    }))
    specs, rows = batch_rows(study)
    assert len(rows) == 4 and [r['index'] for r in rows] == [0, 1, 2, 3]
    for spec, row in zip(specs, rows):
        loop, _ = loop_row(spec, study)
        assert row['status'] == 'ok'
        assert_rows_equal(row, loop)


def test_a_diverging_run_ends_alone_with_its_reason(tmp_path):
    """A run that leaves its torque bound, one that leaves its state bound: the others go on."""
    study = load_study(write_study(tmp_path, 'batch', {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'vary': {'controller.torque_bound': {'values': [1e9, 300.0]},
                 'plant.state_bound': {'values': [1e6, 5.0]}},
        'set': {'duration': 0.2},  # the faults come after about 0.05 s
        'metrics': {'start': 0.1},
    }))
    specs, rows = batch_rows(study)
    statuses = [r['status'] for r in rows]
    assert statuses == ['ok', 'fault', 'fault', 'fault'], [r['reason'] for r in rows]
    for spec, row in zip(specs, rows):
        loop, trajectory = loop_row(spec, study)
        assert row['reason'] == loop['reason']
        assert row['metrics']['steps'] == len(trajectory.t)
        assert_rows_equal(row, loop)
    assert 'out-of-bounds plant state' in rows[1]['reason']
    assert 'out-of-bounds torque' in rows[2]['reason']
    assert rows[0]['metrics']['steps'] == 200 > rows[2]['metrics']['steps'] > 1
    assert all(math.isnan(b) for r in rows[1:] for b in r['ote_bins'])


# ------------------------------------------------------------------------------ summaries
def test_percentile_bands_and_statistics_are_numpys(tmp_path):
    study = load_study(write_study(tmp_path, 'batch', {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'vary': {'plant.backlash.right': {'uniform': [0.2, 2.0]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -1.0}},
        'random': {'samples': 5, 'seed': 7},
        'set': {'duration': 0.4},
        'metrics': {'start': 0.2},
    }))
    specs, rows = batch_rows(study, bins=8)
    own = []
    for spec, row in zip(specs, rows):
        _, trajectory = loop_row(spec, study)
        ote = np.linalg.norm(trajectory['q'] - trajectory['xd'], axis=1)
        own.append([np.mean(part) for part in np.split(ote, 8)])  # 400 steps, 50 a bin
        np.testing.assert_allclose(row['ote_bins'], own[-1], rtol=RTOL)
        row['controller'] = spec.controller
    runs, values = bands(rows, spec.controller)
    assert runs == 5
    expected = np.percentile(np.array(own), PERCENTILES, axis=0)
    for q, e in zip(PERCENTILES, expected):
        np.testing.assert_allclose(values[q], e, rtol=RTOL)
    summary = statistics(rows, [spec.controller])[spec.controller]['steady_rms']
    metric = [r['metrics']['steady_rms'] for r in rows]
    assert summary['runs'] == 5
    assert summary['mean'] == pytest.approx(np.mean(metric), rel=1e-12)
    assert summary['std'] == pytest.approx(np.std(metric), rel=1e-12)
    for q, e in zip(PERCENTILES, np.percentile(metric, PERCENTILES)):
        assert summary[f'p{q}'] == pytest.approx(e, rel=1e-12)


def test_memory_does_not_grow_with_the_duration(tmp_path):
    """A batch keeps no trajectory: doubling the steps leaves its peak memory as it was."""
    peaks = []
    for duration in (0.15, 0.3):
        study = load_study(write_study(tmp_path, f'memory{duration}', {
            'base': str(CONFIG / 'example1_proposed.yaml'),
            'vary': {'controller.k1': {'values': [8.0, 12.0]}},
            'set': {'duration': duration}, 'metrics': {'start': 0.1}}))
        _, runs = tasks(study)
        tracemalloc.start()
        run_batch({'runs': runs, 'band': study.band, 'start': study.start})
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # the 150 more steps of these 2 runs' trajectories would be about 75 kB
    assert peaks[1] < peaks[0] + 30_000, peaks


# ------------------------------------------------------------------------------ planning
def test_batches_split_by_structure_and_size(tmp_path):
    study = load_study(write_study(tmp_path, 'batch', {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'vary': {'plant.substeps': {'values': [1, 2]},
                 'controller.k1': {'values': [8.0, 9.0, 10.0]}},
        'set': {'duration': 0.1}}))
    specs, runs = tasks(study)
    batches = plan(list(zip(specs, runs)), batch_size=2)
    members = [[spec.index for spec, _ in batch] for batch in batches]
    assert members == [[0, 1], [2], [3, 4], [5]]
    with pytest.raises(ValueError):
        plan(list(zip(specs, runs)), batch_size=0)
    assert check_sample(range(10), 3) == [0, 4, 9]
    assert check_sample([3], 2) == [3] and check_sample(range(5), 0) == []


def test_a_disagreement_is_found():
    row = {'status': 'ok', 'reason': '', 'metrics': {'steady_rms': 1.0, 'settled': True,
                                                     'steps': 10, 'settling_time': math.inf}}
    assert compare(row, row, index=3, controller='c')['ok']
    close = dict(row, metrics=dict(row['metrics'], steady_rms=1.0 + 1e-12))
    assert compare(row, close, index=3, controller='c')['ok']
    far = dict(row, metrics=dict(row['metrics'], steady_rms=1.0 + 1e-7))
    result = compare(row, far, index=3, controller='c')
    assert not result['ok'] and 'steady_rms' in result['detail']
    assert not compare(row, dict(row, status='fault'), index=3, controller='c')['ok']


# ------------------------------------------------------------------------------ the study
def small_study(folder):
    return two_run_study(folder, 'small', duration=0.3, start=0.2)


def test_batch_options_are_checked(tmp_path):
    with pytest.raises(StudyError, match='keep-bags'):
        run_study(small_study(tmp_path), tmp_path / 'out', engine='batch', keep_bags=True,
                  progress=None)
    with pytest.raises(StudyError, match='batch-size'):
        run_study(small_study(tmp_path), tmp_path / 'out', engine='batch', batch_size=0,
                  progress=None)


def test_the_mujoco_plant_is_refused(tmp_path):
    path = write_study(tmp_path, 'batch', {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'vary': {'controller.k1': {'values': [8.0, 12.0]}},
        'set': {'duration': 0.1, 'plant.engine': 'mujoco'}})
    with pytest.raises(StudyError, match='mujoco'):
        run_study(path, tmp_path / 'out', engine='batch', progress=None)

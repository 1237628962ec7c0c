"""
Studies of thousands of runs: what expanding one costs, and what a batch study holds.

The figures (ms per run, peak memory of 1,000 against 10,000 runs) are the benchmark's
(`python -m arm_ftc.benchmark.study --scale`); these tests check the structure behind them on
values: each arm's stability check is made once per distinct gains and period, with the
warnings a run resolved on its own gets; the run files libyaml writes are PyYAML's text; a
batch study's rows hold scalars and the figures' summary only; the runs are expanded as their
batches are submitted, a few at a time, and the rows stay on disk.
"""
from concurrent.futures import Future

from arm_ftc.core import stability
from arm_ftc.parameters import resolve, to_parameter_file
from arm_ftc.parameters.outputs import safe_dump
from arm_ftc.study import expand, load_study, table
from arm_ftc.study.figures import BINS
from conftest import CONFIG
import numpy as np
import pytest
import yaml


def gains_study(folder):
    """Write and load Example 1 at two periods and gains, two backlash draws each: 16 runs."""
    path = folder / 'gains.yaml'
    path.write_text(yaml.safe_dump({
        'name': 'gains',
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'controllers': {'proposed': {}, 'baseline': {'controller.phi1': 0.0,
                                                     'controller.phi2': 0.0}},
        'vary': {'control_period': {'values': [0.001, 0.05]},  # 0.05 s breaks the rule
                 'controller.k2': {'values': [10.0, 12.0]},
                 'plant.backlash.right': {'uniform': [0.5, 2.0]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -1.0}},
        'random': {'samples': 2, 'seed': 5},
        'set': {'duration': 0.1}}, sort_keys=False))
    return load_study(path)


def test_expansion_checks_each_gain_once_with_the_warnings_of_a_run_alone(
        tmp_path, monkeypatch):
    study = gains_study(tmp_path)
    calls = []
    broken_loops = stability.broken_loops

    def counted(*arguments):
        calls.append(arguments[-1])
        return broken_loops(*arguments)
    monkeypatch.setattr(stability, 'broken_loops', counted)
    specs = expand(study)
    assert len(specs) == 16 and not any(s.error for s in specs)
    # one check per distinct (period, k2, phi2 of the controller), not one per run
    assert len(calls) == 2 * 2 * 2
    warned = 0
    for spec in specs:
        alone = resolve(spec.given)  # a model of its own: no check reused
        assert spec.warnings == alone.warnings
        assert spec.params_yaml == yaml.dump(yaml.safe_load(spec.params_yaml),
                                             Dumper=yaml.SafeDumper, sort_keys=False)
        assert spec.params_yaml == to_parameter_file(alone)
        warned += any('discrete velocity loop diverges' in w for w in spec.warnings)
    assert warned == 4  # h = 0.05 s with k2 + phi2 = 22 (the proposed controller, k2 = 12)
    assert len(calls) == 8 + 16  # the runs alone made theirs


@pytest.mark.parametrize('text', [
    'urdf/puma560.urdf', '/a path/with spaces/arm.urdf', 'yes', '1e3', "it's", 'a: b # c',
    'x' * 150, ' '.join(['word'] * 60), '', '~', '-', '"quoted"',
    'caf\u00e9/arm.urdf', 'tab\there', 'line\nbreak', '\u4e2d' * 90],  # PyYAML's own for these
    ids=lambda text: text[:10].encode('ascii', 'backslashreplace').decode())
def test_run_files_written_by_libyaml_are_pyyamls_text(text):
    document = {'/**': {'ros__parameters': {'model': 'urdf', 'urdf': {
        'file': text, 'joints': [text, 'shoulder'], 'armature': [0.1, 1e-300]},
        'duration': 20.0, 'flag': True, 'empty': [], 'nan': float('nan')}}}
    assert safe_dump(document) == yaml.safe_dump(document, sort_keys=False)


def test_a_batch_row_holds_scalars_and_the_bands_summary_only(tmp_path):
    """What a study keeps of a run: its scalar metrics and BINS numbers, whatever the steps."""
    from arm_ftc.study.batch import run_batch
    study = gains_study(tmp_path)
    specs = [s for s in expand(study) if s.given['control_period'] == 0.001][:4]
    rows = run_batch({'runs': [{'index': s.index, 'key': s.key, 'params_yaml': s.params_yaml,
                                'name': str(s.index)} for s in specs],
                      'band': study.band, 'start': 0.05})['rows']
    assert [r['status'] for r in rows] == ['ok'] * 4
    for row in rows:
        assert set(row) == {'index', 'key', 'status', 'reason', 'metrics', 'ote_bins', 'timing'}
        assert np.shape(row['ote_bins']) == (BINS,)
        assert all(np.ndim(v) == 0 for v in row['metrics'].values())
        assert all(np.ndim(v) == 0 for v in row['timing'].values())


def test_the_report_draws_a_vector_axis_against_its_mean_and_many_categories_unlabelled():
    """A Monte Carlo's model_error (size 3) is no category per draw: 5,000 labels would be."""
    from arm_ftc.study.report import _x_positions, MAX_CATEGORIES
    from arm_ftc.study.spec import Axis
    draws = [[0.1, -0.2, 0.4], [0.3, 0.3, 0.3]]
    x, labels, name = _x_positions(draws, Axis('model_error', 'random', {}))
    assert x == pytest.approx([0.1, 0.3]) and labels is None and 'mean' in name
    x, labels, name = _x_positions(draws + draws[:1], Axis('model_error', 'grid', {}))
    assert x == [0.0, 1.0, 0.0] and len(labels) == 2 and name == 'model_error'
    assert _x_positions([1, 2.5], Axis('k1', 'grid', {})) == ([1.0, 2.5], None, 'k1')
    assert MAX_CATEGORIES < 100


def test_the_expansion_is_lazy(tmp_path, monkeypatch):
    """iter_runs resolves a run when it is asked for it, not the study's other runs."""
    from arm_ftc.study import spec
    study = gains_study(tmp_path)
    resolved = []
    monkeypatch.setattr(spec, 'resolve', lambda given, **kw: resolved.append(1) or resolve(
        given, **kw))
    runs = spec.iter_runs(study)
    assert not resolved and spec.run_count(study) == 16
    first, second = next(runs), next(runs)
    assert (first.index, second.index) == (0, 1) and len(resolved) == 2
    assert first.params_yaml == expand(study, only=[0])[0].params_yaml
    assert [r.index for r in runs] == list(range(2, 16)) and len(resolved) == 17


class CountingEngine:
    """Batches made in this process, at once; counts the tasks submitted and not collected."""

    description = 'counting'
    slots = 1

    def __init__(self, resolved):
        self.resolved, self.submitted, self.collected = resolved, [], 0
        self.in_flight = []   # tasks submitted and not collected, at each submission

    def submit(self, task, function):
        engine = self

        class Counted(Future):
            def result(self, timeout=None):
                engine.collected += 1
                return super().result(timeout)
        self.submitted.append((len(self.resolved), [r['index'] for r in task['runs']]))
        self.in_flight.append(len(self.submitted) - self.collected)
        future = Counted()
        future.set_result(function(task))
        return future

    def stop(self):
        pass

    def close(self):
        pass


def test_a_study_submits_a_few_batches_at_a_time_and_keeps_its_rows_on_disk(
        tmp_path, monkeypatch):
    """
    The runs are expanded as their batches are submitted, IN_FLIGHT a slot at most.

    8 runs in batches of 2 on one slot, each batch done at once: when batch k is submitted,
    the runs of batches 0 .. k are resolved, no more.
    """
    from arm_ftc.study import engine, run, spec
    path = tmp_path / 'gains.yaml'
    gains_study(tmp_path)
    document = yaml.safe_load(path.read_text())
    document['vary'].pop('control_period')  # no run breaks the rule: one structure
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    resolved = []
    monkeypatch.setattr(spec, 'resolve', lambda given, **kw: resolved.append(1) or resolve(
        given, **kw))
    counting = CountingEngine(resolved)
    monkeypatch.setattr(engine, 'open_engine', lambda *a: counting)
    outcome = run.run_study(path, tmp_path / 'out', engine='batch', workers=1, batch_size=2,
                            check=0, progress=None, report=False)
    assert outcome.counts == {'ok': 8} and outcome.executed == 8
    assert [indices for _, indices in counting.submitted] == [[0, 1], [2, 3], [4, 5], [6, 7]]
    assert max(counting.in_flight) == run.IN_FLIGHT * counting.slots
    # each batch's runs are resolved as it is made, none ahead of it
    assert [expanded for expanded, _ in counting.submitted] == [2, 4, 6, 8]
    # the study holds a status a run; its rows are read back from OUT/runs
    assert isinstance(outcome.rows, table.Rows) and not outcome.rows.memory
    assert [row['index'] for row in outcome.rows] == list(range(8))
    assert (tmp_path / 'out' / 'results.csv').read_text().count('\n') == 9


def test_the_benchmark_finds_the_installed_study_outside_a_checkout(tmp_path, monkeypatch):
    """Installed, the module's folder has no config/: the share directory's is taken."""
    from arm_ftc.benchmark import study as bench
    share = tmp_path / 'share' / 'arm_ftc'
    (share / 'config' / 'studies').mkdir(parents=True)
    for name in ('example1_proposed.yaml', 'studies/monte_carlo_example1.yaml'):
        (share / 'config' / name).write_text((CONFIG / name).read_text())
    monkeypatch.setattr(bench, 'share_directories', lambda: [tmp_path / 'site-packages', share])
    written = yaml.safe_load(bench.write_study(tmp_path, 6, 0.1).read_text())
    assert written['base'] == str(share / 'config' / 'example1_proposed.yaml')
    assert written['random']['samples'] == 3 and written['set']['duration'] == 0.1
    monkeypatch.setattr(bench, 'share_directories', lambda: [tmp_path / 'site-packages'])
    with pytest.raises(SystemExit, match='no config/studies/monte_carlo_example1.yaml'):
        bench.shipped_study()


def test_a_line_of_medians_has_a_fixed_number_of_points():
    """Medians by x up to MAX_POINTS distinct x; beyond, SHARES equal shares of the runs."""
    from arm_ftc.study.report import _medians, MAX_POINTS, SHARES
    xs, ys = np.repeat([1.0, 2.0], 3), np.arange(6.0)
    x, parts, over = _medians(xs, ys, ['k1'])
    assert x.tolist() == [1.0, 2.0] and [p.tolist() for p in parts] == [[0, 1, 2], [3, 4, 5]]
    assert over == 'k1'
    runs = 40 * SHARES
    xs = np.linspace(0.0, 1.0, runs)  # a random axis: every run its own x
    assert runs > MAX_POINTS
    x, parts, over = _medians(xs, xs ** 2, ['model_error'])
    assert len(x) == len(parts) == SHARES and all(len(p) == 40 for p in parts)
    assert x[0] == pytest.approx(np.median(xs[:40])) and over == 'model_error; 40 runs a point'

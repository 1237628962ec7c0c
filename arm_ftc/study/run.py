"""
`run_study`: expand a study, run what is not done yet, write the table and the report.

Output folder (OUT):

    study.yaml            the study file as given
    runs/NNNN.json        one finished run: its row (status, reason, point, metrics, timing)
    runs/NNNN.yaml        the run's full resolved parameter file (`arm-ftc sim --params-file` it)
    results.csv           the table, one row per run, sorted by run index; no wall-clock field
    timings.csv           wall time, steps/s and host of each run (differs run to run)
    report.md, figures/   the report and its plots
    bags/NNNN_<controller>/   the runs' bags, with keep_bags

A run's JSON is written (atomically) as soon as it finishes, so an interrupted study keeps its
finished runs; started again with the same OUT it does only the others. (A batch study's rows
are NNNN.json.held until its check agrees, and deleted if it does not: no stored run.) The
table and the report read the rows back from runs/ one at a time: a study holds its runs'
statuses, the tasks in flight and the report's figures, not its rows. An interrupted study's
table holds the runs it found stored or finished before the stop. A stored run counts as
done when its key -- a hash of the run's resolved parameters and the metric options -- matches.
A resume must end with the table one uninterrupted study would have written, so an OUT whose
runs were made by an edited study file or with other run options (`run_options`, kept in
OUT/options.json) is refused, unless `restart` deletes them first (`check_out`).
"""
from concurrent.futures import FIRST_COMPLETED, wait
import csv
from dataclasses import dataclass, field
import itertools
import math
import os
from pathlib import Path
import sys
import time

from arm_ftc.study import table
from arm_ftc.study.execute import run_task
from arm_ftc.study.spec import iter_runs, load_study, run_count, StudyError


@dataclass
class StudyOutcome:
    """What `run_study` did: every run's row, how many ran now, where the outputs are."""

    out: Path
    rows: table.Rows           # every run's row, by index (read back from OUT/runs/)
    executed: int              # runs executed by this call
    reused: int                # runs found finished in OUT
    total: int
    interrupted: bool = False
    engine: str = ''
    wall_time: float = 0.0
    paths: dict = field(default_factory=dict)
    check: list = field(default_factory=list)  # batch engines: the runs compared with graphs

    @property
    def counts(self):
        """Return {status: number of runs}."""
        return self.rows.counts()

    @property
    def failed(self):
        """Return the number of runs whose status is a failure."""
        return sum(n for status, n in self.counts.items() if status in table.FAILED)


def _clock(seconds):
    if seconds is None or not math.isfinite(seconds):
        return '?'
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    if hours:
        return f'{hours}:{rest // 60:02d}:{rest % 60:02d}'
    return f'{rest // 60}:{rest % 60:02d}'


class Progress:
    """
    Show runs done, failed, remaining and the time left on a stream (stderr).

    On a terminal one line is kept up to date; otherwise each finished run gets a line.
    """

    def __init__(self, stream, total, done, failed, name):
        self.stream, self.total, self.name = stream, total, name
        self.done, self.failed = done, failed
        self.tty = bool(stream is not None and getattr(stream, 'isatty', lambda: False)())
        self.started = time.monotonic()
        self.finished_here = 0
        self.shown = 0.0

    def line(self):
        """Return the status line: done, failed, remaining, elapsed and estimated time left."""
        elapsed = time.monotonic() - self.started
        remaining = self.total - self.done
        left = elapsed / self.finished_here * remaining if self.finished_here else None
        return (f'study {self.name}: {self.done}/{self.total} done ({self.failed} failed), '
                f'{remaining} remaining, '
                f"elapsed {_clock(elapsed)}, left ~{_clock(left) if remaining else '0:00'}")

    def note(self, text):
        """Write a line of text (above the status line on a terminal)."""
        if self.stream is None:
            return
        if self.tty:
            self.stream.write('\r\033[K' + text + '\n' + self.line())
        else:
            self.stream.write(text + '\n')
        self.stream.flush()

    def found(self, row):
        """Count a run found done already (stored, or invalid: it never runs)."""
        self.done += 1
        self.failed += int(row['status'] in table.FAILED)

    def finished(self, row, failed):
        """Count a finished run and show it (on a terminal only if it failed)."""
        self.done += 1
        self.finished_here += 1
        self.failed += int(failed)
        point = ' '.join(f'{k}={table.cell(v)}' for k, v in row['point'].items())
        wall = row.get('timing', {}).get('total_wall_s')
        text = (f"run {row['index']} [{row['controller']}{' ' + point if point else ''}]: "
                f"{row['status']}"
                + (f' ({wall:.1f} s)' if wall else '')
                + (f": {row['reason']}" if row.get('reason') else ''))
        if self.tty and not failed:
            self.tick(force=True)
        elif self.tty:
            self.note(text)
        else:
            self.note(text + '  | ' + self.line())

    def tick(self, force=False):
        """Redraw the status line on a terminal, at most once a second unless `force`."""
        if self.tty and (force or time.monotonic() - self.shown >= 1.0):
            self.stream.write('\r\033[K' + self.line())
            self.stream.flush()
            self.shown = time.monotonic()

    def close(self):
        """End the status line on a terminal."""
        if self.tty:
            self.stream.write('\r\033[K' + self.line() + '\n')
            self.stream.flush()


def default_out(study):
    """Return the default output folder of a study: output/studies/<name>."""
    return Path('output') / 'studies' / study.name


OWNED = ('runs', 'results.csv', 'timings.csv', 'report.md', 'figures', 'bags', 'study.yaml',
         'check.csv', 'summary.csv', 'options.json')


def run_options(study, engine, batch_size):
    """
    Return the options of the command line that change what a run computes (OUT/options.json).

    `--duration` changes every run's parameters. The batch engines' rows differ from the graphs'
    in the last bits and depend on the batch size (`batch`), so a table of both is neither
    study's. The other options change where, how fast or which runs are made, never a stored
    row: --workers, --address, local or dask (the graphs' rows are the same to the bit), batch
    or dask-batch (the same batches), --check, --keep-bags, --retry-failed, and --timeout: a run
    it cuts is a `timeout` row naming it, which --retry-failed redoes with a longer one.
    """
    from arm_ftc.study.engine import BATCH_ENGINES
    if engine not in BATCH_ENGINES:
        return {'duration': study.duration, 'engine': 'graph', 'batch_size': None}
    from arm_ftc.study.batch import DEFAULT_BATCH_SIZE
    return {'duration': study.duration, 'engine': 'batch',
            'batch_size': DEFAULT_BATCH_SIZE if batch_size is None else batch_size}


def _made_with(options):
    """Describe in a user's words the options that made a study's runs, one per changed one."""
    duration = options.get('duration')
    if options.get('engine') == 'batch':
        engine = f"--engine batch or dask-batch, --batch-size {options.get('batch_size')}"
    else:
        engine = 'a graph engine (--engine local or dask)'
    return {'duration': f'--duration {duration:.12g}' if isinstance(duration, (int, float))
            else "the study's own duration",
            'engine': engine}


def _changed_options(out, options):
    """
    Return 'made with X, not Y' for each run option that differs from the runs stored in `out`.

    Nothing when `out` stores no finished run yet, or no record of its options (a folder of a
    version before the record: its runs are taken as they are).
    """
    if options is None or not any((out / 'runs').glob('*.json')):
        return []
    recorded = table.load_row(out / 'options.json')
    if not isinstance(recorded, dict):
        return []
    before, now = _made_with(recorded), _made_with(options)
    changed = []
    if recorded.get('duration') != options['duration']:
        changed.append('duration')
    if (recorded.get('engine'), recorded.get('batch_size')) != (options['engine'],
                                                                options['batch_size']):
        changed.append('engine')
    return [f'made with {before[name]}, not {now[name]}' for name in changed]


def check_out(out, study, restart=False, options=None):
    """
    Refuse an output folder that holds another study's results, or an earlier version's.

    OUT/study.yaml is the study file its runs were made with. Another study (another name) is
    refused; the same study edited since is refused too, since its runs' numbers no longer name
    the same runs, and so is the same study given other run `options` (`run_options`) than its
    stored runs were made with, unless `restart`: then what the study wrote there (OWNED) is
    deleted first. A folder with a study's results but no study.yaml is refused.
    """
    import yaml
    recorded = out / 'study.yaml'
    if not recorded.is_file():
        if (out / 'results.csv').exists() or (out / 'runs').is_dir():
            raise StudyError(f'{out} holds the results of a study that left no study.yaml: '
                             'give another --out')
        return
    text = recorded.read_text(encoding='utf-8', errors='replace')
    if text == study.text:
        changed = _changed_options(out, options)
        if changed and not restart:
            raise StudyError(f"{out} holds runs of study {study.name!r} {'; '.join(changed)}: "
                             'give --restart to delete them and start over, or another --out')
        if changed:
            _delete_owned(out)
        return
    try:
        name = (yaml.safe_load(text) or {}).get('name')
    except (yaml.YAMLError, AttributeError):
        name = None
    if name is not None and str(name) != study.name:
        raise StudyError(f'{out} holds the results of study {str(name)[:80]!r}, not of '
                         f'{study.name!r}: give another --out')
    if not restart:
        raise StudyError(f'{out} holds the runs of another version of study {study.name!r} '
                         f'({recorded} differs from {study.path}): give --restart to delete '
                         'them and start over, or another --out')
    _delete_owned(out)


def _delete_owned(out):
    """Delete what a study writes in `out` (OWNED), nothing else."""
    import shutil
    for name in OWNED:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()


def run_study(study, out=None, *, engine='local', workers=None, address=None, keep_bags=False,
              duration=None, timeout=None, retry_failed=False, progress=sys.stderr, report=True,
              restart=False, batch_size=None, check=None):
    """
    Run a study (a Study or the path of a study file); return a StudyOutcome.

    `timeout` (wall s per run) overrides the study's; `duration` every run's duration.
    `retry_failed` redoes stored runs whose status is not ok. `progress`: a stream or None.
    `restart` deletes the runs in `out` of an earlier version of the study, or made with other
    run options (`run_options`: duration, graph or batch engine, batch size; check_out).
    With a batch engine ('batch', 'dask-batch'): at most `batch_size` runs per batch
    (batch.DEFAULT_BATCH_SIZE), and `check` runs (CHECK_RUNS) also run as graphs and compared.
    A refusal before any run was stored leaves no output folder behind that this call made.
    """
    if not hasattr(study, 'axes'):
        study = load_study(study, duration=duration)
    elif duration is not None:
        study = load_study(study.path, duration=duration)
    timeout = timeout if timeout is not None else study.timeout
    out = Path(out) if out is not None else default_out(study)
    options = run_options(study, engine, batch_size)
    check_out(out, study, restart, options)
    fresh = not out.exists()
    try:
        return _run(study, out, options, timeout, engine=engine, workers=workers,
                    address=address, keep_bags=keep_bags, retry_failed=retry_failed,
                    progress=progress, report=report, batch_size=batch_size, check=check)
    except StudyError:
        # Refused before anything ran (an engine that cannot start, an option the engine
        # refuses): a folder this call made holds only the study's own files, so it goes too.
        if fresh and _only_started(out):
            _delete_owned(out)
            try:
                out.rmdir()
            except OSError:  # something else was put there meanwhile: left as it is
                pass
        raise


def _only_started(out):
    """Return whether `out` holds just what a study writes before its first run."""
    for path in out.iterdir():
        if path.name in ('runs', 'bags') and path.is_dir() and not path.is_symlink():
            if any(path.iterdir()):
                return False
        elif path.name not in ('study.yaml', 'options.json'):
            return False
    return True


IN_FLIGHT = 2  # tasks kept submitted per slot of the engine (one running, one waiting)


def _run(study, out, options, timeout, *, engine, workers, address, keep_bags, retry_failed,
         progress, report, batch_size, check):
    """
    Run the study into `out`, checked by check_out (run_study); return a StudyOutcome.

    The runs are expanded as the engine takes them (`spec.iter_runs`) and at most IN_FLIGHT
    tasks per slot of the engine are submitted at a time: a run's parameter file is made when
    its task (a run, or its batch) is about to be submitted and dropped once its row is stored.
    The rows stay on disk (`table.Rows`), so a study holds a byte per run, not its rows.
    """
    from arm_ftc.study.engine import BATCH_ENGINES, default_workers, open_engine
    runs_dir = out / 'runs'
    runs_dir.mkdir(parents=True, exist_ok=True)
    for left in runs_dir.glob(f'*{HELD}'):  # unchecked rows of a study killed before its check
        left.unlink()
    (out / 'study.yaml').write_text(study.text)
    table.write_json_atomic(out / 'options.json', options)
    total = run_count(study)
    rows = table.Rows(runs_dir, total)
    meter = Progress(progress, total, 0, 0, study.name)
    batched = engine in BATCH_ENGINES
    if batched:
        from arm_ftc.study.batch import DEFAULT_BATCH_SIZE
        batch_size = DEFAULT_BATCH_SIZE if batch_size is None else batch_size
        if batch_size < 1:
            raise StudyError(f'--batch-size: batch size must be at least 1, got {batch_size}')
    found = {'reused': 0, 'stale': 0, 'pending': 0}

    def pending():
        """Yield (spec, stem, base, task) of each run to make; count the others in `rows`."""
        for spec in iter_runs(study):
            stem = rows.stem(spec.index)
            base = {'index': spec.index, 'controller': spec.controller, 'point': spec.point,
                    'key': spec.key}
            if spec.error:
                row = dict(base, status='invalid', reason=spec.error, metrics={},
                           params_file='')
                rows.keep(row)
                meter.found(row)
                meter.note(f'run {spec.index} [{spec.controller}]: invalid: {spec.error}')
                continue
            stored = table.load_row(runs_dir / f'{stem}.json')
            if _usable(stored, retry_failed) and stored.get('key') == spec.key:
                if any(stored.get(name) != value for name, value in base.items()):
                    table.write_json_atomic(runs_dir / f'{stem}.json', dict(stored, **base))
                rows.stored(spec.index, stored)
                meter.found(stored)
                found['reused'] += 1
                continue
            # a stored row of other parameters: the base file (or a file it names) was edited
            found['stale'] += stored is not None and stored.get('key') != spec.key
            found['pending'] += 1
            bag = (out / 'bags' / f'{stem}_{spec.controller}').resolve() if keep_bags else None
            yield spec, stem, base, _task(study, spec, stem, timeout, bag)
        stale, reused = found['stale'], found['reused']
        if stale:
            runs = f'{stale} stored run was' if stale == 1 else f'{stale} stored runs were'
            meter.note(f'study {study.name}: {runs} made in {out} with other parameters (the '
                       'base file, or a file it names, changed since): run again')
        if reused:
            meter.note(f'study {study.name}: {reused} of {total} runs already done in {out}; '
                       f"{found['pending']} to run")

    stream = pending()
    slots = workers or default_workers()
    # the first runs, before an engine is opened: none (nothing to do) opens none, and a few
    # open no more workers than they need
    ahead = list(itertools.islice(stream, slots * (batch_size if batched else 1)))
    started = time.perf_counter()
    executed, interrupted, description, checked = 0, False, '', []
    if ahead and batched:
        if keep_bags:
            raise StudyError('--keep-bags: a batch engine records no bags (run the study with '
                             '--engine local for them, or `arm-ftc sim` a run: runs/NNNN.yaml)')
        executed, interrupted, description, checked = _run_batched(
            study, itertools.chain(ahead, stream), ahead, rows, runs_dir, meter, engine=engine,
            workers=workers, address=address, batch_size=batch_size, timeout=timeout,
            check=CHECK_RUNS if check is None else check, retry_failed=retry_failed, out=out)
    elif ahead:
        if keep_bags:
            (out / 'bags').mkdir(exist_ok=True)
        count = workers if address else min(slots, len(ahead))
        engine_ = open_engine(engine, count, address)
        description = engine_.description
        meter.note(f'study {study.name}: runs on {description}')
        tasks = ((task, run_task, (spec, stem, base))
                 for spec, stem, base, task in itertools.chain(ahead, stream))
        del ahead
        in_flight = {}
        try:
            for future, what in _bounded(engine_, tasks, in_flight, meter):
                executed += _collect(future, what, rows, runs_dir, meter)
        except KeyboardInterrupt:
            interrupted = True
            meter.note(f'study {study.name}: interrupted; stopping the runs in progress '
                       f'(finished runs are kept; run the same command again to resume)')
            engine_.stop()
            for future, what in in_flight.items():  # runs that finished before the stop
                if (future.done() and not future.cancelled() and future.exception() is None
                        and what[0].index not in rows):
                    executed += _collect(future, what, rows, runs_dir, meter)
        finally:
            try:
                engine_.close()
            except BaseException:  # a second Ctrl-C, or a cluster already gone
                pass
    meter.close()
    outcome = StudyOutcome(out=out, rows=rows, executed=executed, reused=found['reused'],
                           total=total, interrupted=interrupted or len(rows) < total,
                           engine=description, wall_time=time.perf_counter() - started,
                           check=checked)
    outcome.paths['results'] = table.write_csv(out / 'results.csv', rows, study.columns)
    outcome.paths['timings'] = table.write_timings(out / 'timings.csv', rows)
    if report:
        from arm_ftc.study.report import write_report
        outcome.paths.update(write_report(study, outcome))
    return outcome


def _usable(stored, retry_failed):
    """Return whether a stored row counts as done (its key aside)."""
    return (stored is not None and stored.get('status') in table.STATUSES
            and not (retry_failed and stored['status'] != 'ok'))


def _task(study, spec, stem, timeout, bag):
    """Return the task of a graph run of `spec` (execute.run_task); bag: a folder or None."""
    return {'index': spec.index, 'key': spec.key, 'params_yaml': spec.params_yaml,
            'band': study.band, 'start': study.start, 'timeout': timeout,
            'bag': str(bag) if bag else None, 'name': f'{stem}_{spec.controller}'}


def _bounded(engine, tasks, in_flight, meter):
    """
    Submit `tasks` ((task, function, what), lazily) to `engine`, at most IN_FLIGHT a slot.

    Yield (future, what) of each task as it finishes; `in_flight` holds the submitted ones not
    yielded yet (for an interrupted study to collect the finished ones).
    """
    limit = IN_FLIGHT * max(1, getattr(engine, 'slots', 1))
    tasks = iter(tasks)
    more = True
    while True:
        while more and len(in_flight) < limit:
            item = next(tasks, None)
            if item is None:
                more = False
                break
            task, function, what = item
            in_flight[engine.submit(task, function)] = what
        if not in_flight:
            return
        done, _ = wait(in_flight, timeout=1.0, return_when=FIRST_COMPLETED)
        for future in done:
            yield future, in_flight.pop(future)
        meter.tick()


def _lost(error):
    """Return, on one line, why the engine lost a task (its worker died, cannot import, ...)."""
    return ' '.join(f'{type(error).__name__}: {error}'.split())


def _collect(future, what, rows, runs_dir, meter):
    """Store a finished run's row; 1 if it counts as executed, 0 if it was interrupted."""
    spec, stem, base = what
    if future.cancelled():
        return 0
    try:
        result = future.result()
    except KeyboardInterrupt:
        raise
    except BaseException as error:
        # The engine lost the task (its worker died, the cluster cannot import arm_ftc, ...):
        # a row for this session, but not stored, so a resumed study tries it again.
        row = dict(base, status='error',
                   reason=f'the engine lost the run (not kept): {_lost(error)}',
                   metrics={}, params_file='')
        rows.keep(row)
        meter.finished(row, True)
        return 1
    if result.get('status') == 'interrupted':
        meter.note(f"run {spec.index} [{spec.controller}]: {result.get('reason', 'interrupted')}; "
                   'not kept, it is done again when the study is resumed')
        return 0
    return _store(result, what, rows, runs_dir, meter)


def _row(result, what):
    """Return a finished run's row: its result and what the study knows of it."""
    spec, stem, base = what
    row = dict(result, **base, params_file=f'runs/{stem}.yaml')
    row.setdefault('metrics', {})
    row.setdefault('reason', '')
    return row


def _store(result, what, rows, runs_dir, meter):
    """Store a finished run's row (OUT/runs/NNNN.json and .yaml); return 1."""
    spec, stem, base = what
    row = _row(result, what)
    (runs_dir / f'{stem}.yaml').write_text(spec.params_yaml)
    spec.params_yaml = None  # on disk now
    table.write_json_atomic(runs_dir / f'{stem}.json', row)
    rows.stored(spec.index, row)
    meter.finished(row, row['status'] in table.FAILED)
    return 1


HELD = '.held'  # suffix of a batch's run files until its check agrees (not a stored run)


def _hold(result, what, rows, runs_dir, meter):
    """Write a batch's row and file as held (NNNN.json.held, NNNN.yaml.held), not stored."""
    spec, stem, base = what
    row = _row(result, what)
    (runs_dir / f'{stem}.yaml{HELD}').write_text(spec.params_yaml)
    spec.params_yaml = None
    table.write_json_atomic(runs_dir / f'{stem}.json{HELD}', row)
    rows.hold(spec.index, row)
    meter.finished(row, row['status'] in table.FAILED)
    return row


def _release(rows, runs_dir):
    """Store the held rows (their check agreed); return how many."""
    indices = rows.release()
    for index in indices:
        stem = rows.stem(index)
        for name in (f'{stem}.yaml', f'{stem}.json'):  # the row last: a run stored is whole
            os.replace(runs_dir / f'{name}{HELD}', runs_dir / name)
    return len(indices)


def _discard(rows, runs_dir):
    """Delete the held rows (their check disagreed, or the study stopped before it)."""
    for index in rows.held_indices():
        stem = rows.stem(index)
        for name in (f'{stem}.json', f'{stem}.yaml'):
            (runs_dir / f'{name}{HELD}').unlink(missing_ok=True)
    rows.drop_held()


CHECK_RUNS = 2  # runs of a batch study also run as graphs, by default


def check_sample(indices, count):
    """Return `count` of `indices` (the pending runs, by index), evenly spaced, first and last."""
    indices = sorted(indices)
    if count <= 0 or not indices:
        return []
    if count == 1 or len(indices) == 1:
        return [int(indices[0])]
    count = min(count, len(indices))
    return sorted({int(indices[round(i * (len(indices) - 1) / (count - 1))])
                   for i in range(count)})


def _not_stored(rows, retry_failed):
    """Return the indices of the runs with no stored row that counts as done (its key aside)."""
    runs_dir = rows.runs_dir
    names = {entry.name for entry in os.scandir(runs_dir) if entry.name.endswith('.json')}
    return [index for index in range(rows.total) if f'{rows.stem(index)}.json' not in names
            or not _usable(table.load_row(runs_dir / f'{rows.stem(index)}.json'), retry_failed)]


def _run_batched(study, stream, ahead, rows, runs_dir, meter, *, engine, workers, address,
                 batch_size, timeout, check, retry_failed, out):
    """
    Run the runs of `stream` as batches (`batch.run_batch`), a sample also as graphs.

    The sample is `check` runs evenly spaced over those not stored yet (check_sample), their
    graphs submitted first. Until they agree with their batches' rows (`compare`, written to
    OUT/check.csv), the batches' rows are held on disk (HELD), and a disagreement raises
    StudyError (they are deleted: nothing of the batches is stored); then they are stored.
    Return (executed, interrupted, engine description, the comparisons).
    """
    from arm_ftc.study.batch import compare, iter_plan, run_batch
    from arm_ftc.study.engine import default_workers, open_engine
    from arm_ftc.study.figures import BINS
    sample = {}
    if check > 0:
        chosen = check_sample(_not_stored(rows, retry_failed), check)
        sample = {spec.index: spec for spec in iter_runs(study, chosen) if not spec.error}
    slots = workers or default_workers()
    first = sum(1 for _ in iter_plan(ahead, batch_size))  # at least as many batches as these
    count = workers if address else min(slots, first + len(sample))
    engine_ = open_engine(engine, count, address)
    size_text = f'of at most {batch_size} runs, {len(sample)} of them also as graphs'
    meter.note(f'study {study.name}: runs on {engine_.description}: batches {size_text}')
    batches = [0]

    def tasks():
        for index, spec in sample.items():
            task = _task(study, spec, rows.stem(index), timeout, None)
            yield task, run_task, ('graph', [index])
        for batch in iter_plan(stream, batch_size):
            task = {'runs': [{k: t[k] for k in ('index', 'key', 'params_yaml', 'name')}
                             for _, _, _, t in batch],
                    'band': study.band, 'start': study.start, 'bins': BINS}
            # the batch's task carries the runs' files now: one copy until they are stored
            for spec, _, _, t in batch:
                spec.given = None
                t.pop('params_yaml')
            batches[0] += 1
            yield task, run_batch, ('batch', {spec.index: (spec, stem, base)
                                              for spec, stem, base, _ in batch})
    del ahead
    graphs, held, comparisons = {}, {}, []
    verified = not sample
    executed, interrupted = 0, False
    in_flight = {}

    def verify(final=False):
        """Compare the sample once its graphs and batch rows are in; store the held rows."""
        nonlocal verified, comparisons
        ready = [i for i in sample if i in graphs and i in held]
        if len(ready) < len(sample) and not final:
            return 0
        comparisons = [compare(held[i], graphs[i], index=i, controller=sample[i].controller)
                       for i in ready]
        if comparisons:
            write_check(out / 'check.csv', comparisons)
        wrong = [c for c in comparisons if not c['ok']]
        if wrong:
            raise StudyError(
                f"the batch engine disagrees with the graph on run {wrong[0]['run']}: "
                f"{wrong[0]['detail']} (OUT/check.csv; batch rows not kept). Run the "
                'study with --engine local, and report this')
        verified = True
        if comparisons:
            worst = max(c['worst_relative'] for c in comparisons)
            meter.note(f'study {study.name}: runs {", ".join(map(str, ready))} as graphs '
                       f'agree with the batch (worst relative difference {worst:.2g})')
        return _release(rows, runs_dir)

    try:
        for future, (kind, what) in _bounded(engine_, tasks(), in_flight, meter):
            try:
                result = future.result()
            except KeyboardInterrupt:
                raise
            except BaseException as error:
                lost = [{'index': i, 'status': 'error', 'metrics': {},
                         'reason': f'the engine lost the run: {_lost(error)}'} for i in what]
                result = {'rows': lost} if kind == 'batch' else lost[0]
            if kind == 'graph':
                graphs[what[0]] = result
            else:
                for row in result['rows']:
                    index = row['index']
                    if verified:
                        executed += _store(row, what[index], rows, runs_dir, meter)
                    else:
                        row = _hold(row, what[index], rows, runs_dir, meter)
                        if index in sample:
                            held[index] = row
            if not verified:
                executed += verify()
        if not verified:  # every task is done: a sampled run no batch made is not compared
            executed += verify(final=True)
    except KeyboardInterrupt:
        interrupted = True
        meter.note(f'study {study.name}: interrupted; stopping (finished batches are kept '
                   'once checked; run the same command again to resume)')
        engine_.stop()
    except BaseException:
        engine_.stop()
        raise
    finally:
        _discard(rows, runs_dir)
        try:
            engine_.close()
        except BaseException:
            pass
    plural = 'es' if batches[0] != 1 else ''
    return (executed, interrupted, f'{engine_.description}: {batches[0]} batch{plural} '
            f'{size_text}', comparisons)


def write_check(path, comparisons):
    """Write the batch-against-graph comparisons (OUT/check.csv); return `path`."""
    names = ('run', 'controller', 'ok', 'status_batch', 'status_graph', 'worst_relative',
             'worst_metric', 'detail')
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(names)
        for c in comparisons:
            writer.writerow([table.cell(c[name]) for name in names])
    return path

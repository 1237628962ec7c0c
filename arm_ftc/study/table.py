"""
The study's table: one row per run, persisted one JSON per run, written as CSV.

A row is what `execute.run_task` returns plus what the study knows of the run: index,
controller, the varied values (`point`), the file of its full parameters. The compared table
(`results.csv`) holds nothing that depends on the wall clock or on the machine; wall times and
hosts go to `timings.csv`.

A study's rows stay on disk (`Rows`): what it holds of a stored run is its status, one byte,
and the table's columns are collected as the rows come (`Columns`), so that writing the table
and the report reads each row back in turn instead of holding them all.
"""
import csv
import json
import math
import os
from pathlib import Path

from arm_ftc.study.execute import PER_JOINT_METRICS, SCALAR_METRICS
import numpy as np

STATUSES = ('ok', 'fault', 'timeout', 'error', 'invalid')
FAILED = ('fault', 'timeout', 'error', 'invalid')
HEAD = ('run', 'controller')
TAIL = ('status', 'reason')
METRICS = SCALAR_METRICS + ('peak_tau', 'peak_psi')


def run_stem(index, total):
    """Return the zero-padded file stem of run `index` of `total` (at least four digits)."""
    return f'{index:0{max(4, len(str(max(total - 1, 0))))}d}'


def write_json_atomic(path, data):
    """Write `data` as JSON through a temporary file, so `path` is never left half-written."""
    path = Path(path)
    temporary = path.with_name(path.name + '.part')
    temporary.write_text(json.dumps(data, indent=1))  # key order is column order
    os.replace(temporary, path)


def load_row(path):
    """Return the row stored at `path`, or None if it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None  # a torn or foreign file: the run is done again


def cell(value):
    """Format a value as a CSV cell: '' for None, true/false, floats that round-trip, JSON."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isnan(value):
            return 'nan'
        if math.isinf(value):
            return 'inf' if value > 0 else '-inf'
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


class Columns:
    """
    The table's metric columns beyond METRICS, collected row by row in any order.

    Each name is kept with where it first appears in run-index order -- (run, position in its
    row) -- so the columns are those of the rows sorted by index, whatever order they came in.
    """

    def __init__(self):
        self.first = {}

    def add(self, index, metrics):
        """Take the metric names of run `index`'s row."""
        for position, name in enumerate(metrics):
            if name not in METRICS:
                seen = self.first.get(name)
                if seen is None or (index, position) < seen:
                    self.first[name] = (index, position)

    def update(self, other):
        """Take the names another Columns collected."""
        for name, (index, position) in other.first.items():
            seen = self.first.get(name)
            if seen is None or (index, position) < seen:
                self.first[name] = (index, position)

    def names(self, varied):
        """Column order: run, controller, varied, status, reason, metrics, per joint, file."""
        extra = sorted(self.first, key=self.first.get)
        order = {name: i for i, name in enumerate(PER_JOINT_METRICS + ('theta_hat_final',))}
        extra.sort(key=lambda name: order.get(name.split('.')[0], len(order)))  # stable
        return list(HEAD) + list(varied) + list(TAIL) + list(METRICS) + extra + ['params_file']


def columns(rows, varied):
    """Column order: run, controller, varied values, status, reason, metrics, per joint, file."""
    collected = Columns()
    for row in rows:
        collected.add(row['index'], row.get('metrics', {}))
    return collected.names(varied)


class Rows:
    """
    A study's rows by run index, read back from OUT/runs/NNNN.json when iterated.

    Of a stored run (`stored`) only its status is held; a row that is not stored -- an invalid
    run's, one the engine lost (`keep`) -- is held whole. Rows a batch engine holds until its
    check (`hold`) count once `release`d. Iteration is in run-index order, each row read when
    it comes (its `ote_bins` an array), so a pass over the rows holds one at a time.
    """

    def __init__(self, runs_dir, total):
        self.runs_dir, self.total = Path(runs_dir), total
        self.status = np.full(total, -1, dtype=np.int8)   # STATUSES index; -1: no row
        self.held = np.full(total, -1, dtype=np.int8)
        self.memory = {}
        self.columns, self.held_columns = Columns(), Columns()

    def stem(self, index):
        """Return the file stem of run `index` (NNNN, as run_stem)."""
        return run_stem(index, self.total)

    def stored(self, index, row):
        """Count run `index`'s row, stored in runs/NNNN.json."""
        self.status[index] = STATUSES.index(row['status'])
        self.columns.add(index, row.get('metrics', {}))
        self.memory.pop(index, None)

    def keep(self, row):
        """Hold a row that is not stored (an invalid run's, a lost run's)."""
        self.status[row['index']] = STATUSES.index(row['status'])
        self.columns.add(row['index'], row.get('metrics', {}))
        self.memory[row['index']] = row

    def hold(self, index, row):
        """Note a row that counts only once `release`d (a batch's, before its check)."""
        self.held[index] = STATUSES.index(row['status'])
        self.held_columns.add(index, row.get('metrics', {}))

    def held_indices(self):
        """Return the indices of the held rows."""
        return [int(i) for i in np.flatnonzero(self.held >= 0)]

    def release(self):
        """Count the held rows (now stored); return their indices."""
        indices = self.held_indices()
        self.status[indices] = self.held[indices]
        self.columns.update(self.held_columns)
        self.drop_held()
        return indices

    def drop_held(self):
        """Forget the held rows."""
        self.held[:] = -1
        self.held_columns = Columns()

    def __contains__(self, index):
        return bool(self.status[index] >= 0)

    def __len__(self):
        return int(np.count_nonzero(self.status >= 0))

    def __iter__(self):
        for index in np.flatnonzero(self.status >= 0):
            index = int(index)
            if index in self.memory:
                yield self.memory[index]
                continue
            row = load_row(self.runs_dir / f'{self.stem(index)}.json')
            if row is None:  # deleted since it was stored: the next session makes it again
                continue
            if row.get('ote_bins') is not None:
                row['ote_bins'] = np.asarray(row['ote_bins'], dtype=float)
            yield row

    def counts(self):
        """Return {status: number of runs}, in STATUSES order."""
        found = np.bincount(self.status[self.status >= 0], minlength=len(STATUSES))
        return {status: int(n) for status, n in zip(STATUSES, found) if n}


def flatten(row, varied):
    """Return a row as {column: value}, its varied values and metrics beside the fixed fields."""
    out = {'run': row['index'], 'controller': row['controller'], 'status': row['status'],
           'reason': row.get('reason', ''), 'params_file': row.get('params_file', '')}
    out.update({name: row['point'].get(name) for name in varied})
    out.update(row.get('metrics', {}))
    return out


def write_csv(path, rows, varied):
    """Write the table (results.csv), sorted by run index; return `path`. `rows`: Rows or list."""
    if isinstance(rows, Rows):
        names = rows.columns.names(varied)
    else:
        rows = sorted(rows, key=lambda r: r['index'])
        names = columns(rows, varied)
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(names)
        for row in rows:
            flat = flatten(row, varied)
            writer.writerow([cell(flat.get(name)) for name in names])
    return path


def write_timings(path, rows):
    """Write each run's wall time, steps/s and host (timings.csv), by run index; return `path`."""
    timing_columns = ('wall_time_s', 'total_wall_s', 'steps_per_second', 'host')
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(['run', 'controller', 'status', *timing_columns])
        for row in rows if isinstance(rows, Rows) else sorted(rows, key=lambda r: r['index']):
            timing = row.get('timing', {})
            writer.writerow([row['index'], row['controller'], row['status']]
                            + [cell(timing.get(k)) for k in timing_columns])
    return path

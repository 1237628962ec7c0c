"""
The study's table: one row per run, persisted one JSON per run, written as CSV.

A row is what `execute.run_task` returns plus what the study knows of the run: index,
controller, the varied values (`point`), the file of its full parameters. The compared table
(`results.csv`) holds nothing that depends on the wall clock or on the machine; wall times and
hosts go to `timings.csv`.
"""
import csv
import json
import math
import os
from pathlib import Path

from arm_ftc.study.execute import PER_JOINT_METRICS, SCALAR_METRICS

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


def columns(rows, varied):
    """Column order: run, controller, varied values, status, reason, metrics, per joint, file."""
    extra = []
    for row in rows:
        for name in row.get('metrics', {}):
            if name not in METRICS and name not in extra:
                extra.append(name)
    order = {name: i for i, name in enumerate(PER_JOINT_METRICS + ('theta_hat_final',))}
    extra.sort(key=lambda name: order.get(name.split('.')[0], len(order)))  # stable within a group
    return list(HEAD) + list(varied) + list(TAIL) + list(METRICS) + extra + ['params_file']


def flatten(row, varied):
    """Return a row as {column: value}, its varied values and metrics beside the fixed fields."""
    out = {'run': row['index'], 'controller': row['controller'], 'status': row['status'],
           'reason': row.get('reason', ''), 'params_file': row.get('params_file', '')}
    out.update({name: row['point'].get(name) for name in varied})
    out.update(row.get('metrics', {}))
    return out


def write_csv(path, rows, varied):
    """Write the table (results.csv), sorted by run index; return `path`."""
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
        for row in sorted(rows, key=lambda r: r['index']):
            timing = row.get('timing', {})
            writer.writerow([row['index'], row['controller'], row['status']]
                            + [cell(timing.get(k)) for k in timing_columns])
    return path

"""
OUT/report.md and its plots: each metric against each varied parameter, a line per controller.

One PNG per independent varied parameter (ties, `same_as`, follow their target and get none),
four panels: steady RMS OTE, max OTE in the steady window, settling time, peak |tau|. Only runs
with status ok are drawn; a run that never settled is a marker at the top of its panel. Where
other parameters vary too, each combination of them is its own line when there are at most
four, else the median over them is drawn with the min-max range shaded (over SHARES equal
shares of the runs sorted by x where there are more than MAX_POINTS distinct x, as a random
axis has: a figure of a fixed size, whatever the number of runs). Random axes are drawn as
points, not lines; a random axis of vectors (`size: N`) against the mean of each draw's
entries, since every draw is a category of its own. Categories (lists, strings) get a tick
label each up to MAX_CATEGORIES, else their draw order only.

A Monte Carlo study (one with random axes) also gets, per controller, the summary statistics of
its metrics over the ok runs (`figures.statistics`: mean, std, percentiles; also OUT/summary.csv)
and a figure of the OTE's 5-25-50-75-95 percentile bands over time (`figures.bands`, from each
run's mean OTE per time bin).
"""
from array import array
import csv
import itertools
import math
from pathlib import Path

from arm_ftc.study.figures import bands, PERCENTILES, statistics, SUMMARISED
from arm_ftc.study.table import cell, FAILED
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory
import numpy as np

DPI = 110
# (metric, panel title, log y axis allowed)
PANELS = (('steady_rms', 'steady RMS OTE (rad)', True),
          ('steady_max', 'max OTE, steady window (rad)', True),
          ('settling_time', 'settling time (s)', False),
          ('peak_tau', 'peak |tau| (N m)', True))
# (metric, column title) of the table in report.md
TABLE = (('settling_time', 'settling time (s)'), ('steady_rms', 'steady RMS OTE (rad)'),
         ('steady_max', 'max OTE t >= start (rad)'), ('max_ote', 'max OTE (rad)'),
         ('peak_tau', 'peak |tau| (N m)'))
MAX_LINES = 4
MAX_CATEGORIES = 24
MAX_POINTS = 100  # distinct x of a line of medians; more are drawn as SHARES shares of the runs
SHARES = 50
MAX_TABLE_ROWS = 200


def _fmt(value, digits=4):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    if isinstance(value, float) and math.isinf(value):
        return 'never'
    if isinstance(value, float):
        return f'{value:.{digits}g}'
    if isinstance(value, list):
        return '[' + ', '.join(_fmt(v, digits) for v in value) + ']'
    return str(value)


def _numeric(values):
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _x_positions(values, axis):
    """
    Return (x, category labels or None, x axis label) of a varied parameter's `values`.

    Numeric x for scalars and the mean entry of a random axis's vectors; categories, in
    first-seen order, for other lists and strings (`AxisData`, which the figures use).
    """
    rows = [{'point': {axis.name: v}} for v in values]
    data = AxisData(axis, _axis_kinds(rows, [axis])[axis.name], [])
    xs = [data.x(v) for v in values]
    labels = list(data.categories) if data.kind == 'category' else None
    return xs, labels, f'{axis.name} (mean of the entries)' if data.kind == 'mean' else axis.name


def _axis_kinds(rows, axes):
    """
    Return {axis name: 'numeric', 'mean' or 'category'}: how each axis's values are placed.

    As `_x_positions` decides over all of an axis's values, in one pass over `rows`.
    """
    numeric = {a.name: True for a in axes}
    vectors = {a.name: a.kind == 'random' for a in axes}
    for row in rows:
        for name in numeric:
            value = row['point'][name]
            numeric[name] = numeric[name] and _numeric([value])
            vectors[name] = vectors[name] and isinstance(value, list) and _numeric(value)
    return {name: 'numeric' if numeric[name] else 'mean' if vectors[name] else 'category'
            for name in numeric}


class AxisData:
    """
    What the panels of one varied parameter draw, gathered row by row: no row is kept.

    Per controller, per line (a combination of the other parameters' values, up to MAX_LINES,
    else one line of them all), the x of each ok run and its PANELS metrics, as float arrays.
    """

    def __init__(self, axis, kind, others):
        self.axis, self.kind, self.others = axis, kind, others
        self.categories = {}
        self.smallest = math.inf  # of every run's x, for a log axis
        self.lines = {}           # controller -> {combination: {'x': ..., metric: ...}}
        self.aggregate = {}       # controller -> more than MAX_LINES combinations

    def x(self, value):
        """Return the x of a value of the axis (`_x_positions`)."""
        if self.kind == 'numeric':
            return float(value)
        if self.kind == 'mean':
            return float(np.mean(value))
        return self.categories.setdefault(cell(value), float(len(self.categories)))

    def add(self, row):
        """Take a row (every run's x counts for the categories; ok runs are drawn)."""
        x = self.x(row['point'][self.axis.name])
        self.smallest = min(self.smallest, x)
        if row['status'] != 'ok':
            return
        controller = row['controller']
        lines = self.lines.setdefault(controller, {})
        combination = () if self.aggregate.get(controller) else tuple(
            cell(row['point'][o]) for o in self.others)
        if combination not in lines:
            if len(lines) == MAX_LINES:  # one more: a line of them all, as their median
                self.aggregate[controller] = True
                merged = _columns()
                for line in lines.values():
                    for name, values in line.items():
                        merged[name].extend(values)
                lines.clear()
                combination = ()
                lines[combination] = merged
            else:
                lines[combination] = _columns()
        line = lines[combination]
        line['x'].append(x)
        for metric, _, _ in PANELS:
            line[metric].append(_metric(row['metrics'].get(metric)))


def _medians(xs, ys, others):
    """
    Return (x, y of each x, what the median is over) of a line of many combinations.

    `xs`, `ys` sorted by x. Each distinct x gets the y of its runs; more than MAX_POINTS of
    them (a random axis: every run its own x) are SHARES equal shares of the runs instead, at
    their median x, so that the line has a fixed number of points whatever the runs.
    """
    x, first = np.unique(xs, return_index=True)
    if len(x) <= MAX_POINTS:
        return x, np.split(ys, first[1:]), ', '.join(others)
    edges = np.unique(np.linspace(0, len(xs), SHARES + 1).round().astype(int))
    x = [float(np.median(xs[a:b])) for a, b in zip(edges[:-1], edges[1:])]
    return x, [ys[a:b] for a, b in zip(edges[:-1], edges[1:])], (
        f"{', '.join(others)}; {len(xs) // (len(edges) - 1)} runs a point")


def _columns():
    return {name: array('d') for name in ('x',) + tuple(m for m, _, _ in PANELS)}


def _metric(value):
    """Return a metric as a float: NaN for a stored null or a non-number (not drawn)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)


def gather_axes(study, rows):
    """Return an AxisData of each independent varied parameter, in two passes over `rows`."""
    axes = study.independent_axes
    kinds = _axis_kinds(rows, axes)
    data = [AxisData(a, kinds[a.name], [o.name for o in axes if o.name != a.name])
            for a in axes]
    for row in rows:
        for one in data:
            one.add(row)
    return data


def parameter_figure(study, data, path):
    """
    Draw the four metric panels of an AxisData against its varied parameter; return `path`.

    Only ok runs are drawn; a run that never settled is a marker at the top of its panel.
    """
    axis = data.axis
    controllers = list(study.controllers)
    others = data.others
    labels = list(data.categories) if data.kind == 'category' else None
    xlabel = f'{axis.name} (mean of the entries)' if data.kind == 'mean' else axis.name
    figure = Figure(figsize=(10.5, 7.2), dpi=DPI)
    FigureCanvasAgg(figure)
    panels = figure.subplots(2, 2, squeeze=False).ravel()
    colors = [f'C{i}' for i in range(10)]
    for panel, (metric, title, logy) in zip(panels, PANELS):
        drawn_positive = []
        for c, controller in enumerate(controllers):
            groups = data.lines.get(controller, {})
            aggregate = data.aggregate.get(controller, False)
            for g, (combo, line) in enumerate(sorted(groups.items())):
                label = controller
                if combo:
                    label += ' (' + ', '.join(f'{o}={v}' for o, v in zip(others, combo)) + ')'
                xs = np.frombuffer(line['x'], dtype=float)
                ys = np.frombuffer(line[metric], dtype=float)
                order = np.lexsort((ys, xs))
                xs, ys = xs[order], ys[order]
                finite = np.isfinite(ys)
                never = xs[np.isinf(ys)].tolist()
                fx, fy = xs[finite], ys[finite]
                style = {'color': colors[c % 10], 'linestyle': ('-', '--', ':', '-.')[g % 4]}
                if aggregate and fx.size:
                    x, parts, over = _medians(fx, fy, others)
                    panel.plot(x, [float(np.median(p)) for p in parts], marker='o', ms=3,
                               label=f'{controller} (median over {over})', **style)
                    panel.fill_between(x, [p.min() for p in parts], [p.max() for p in parts],
                                       color=style['color'], alpha=0.15, linewidth=0)
                elif fx.size:
                    if axis.kind == 'random':
                        panel.plot(fx, fy, linestyle='none', marker='o',
                                   ms=4, color=style['color'], label=label)
                    else:
                        panel.plot(fx, fy, marker='o', ms=4, label=label, **style)
                elif never:
                    panel.plot([], [], label=label, **style)
                drawn_positive += fy[fy > 0].tolist()
                if never:
                    top = blended_transform_factory(panel.transData, panel.transAxes)
                    panel.plot(never, [0.96] * len(never), transform=top, linestyle='none',
                               marker='^', mfc='none', color=style['color'])
        if logy and drawn_positive and max(drawn_positive) / min(drawn_positive) > 30:
            panel.set_yscale('log')
        elif metric == 'settling_time':
            panel.set_ylim(bottom=0)
        if axis.log and labels is None and data.smallest > 0:
            panel.set_xscale('log')
        if labels is not None and len(labels) <= MAX_CATEGORIES:
            panel.set_xticks(range(len(labels)), labels, rotation=20, fontsize=7)
        elif labels is not None:
            xlabel = f'{axis.name} ({len(labels)} values, in order)'
        never_note = ' (^: never settled)' if metric == 'settling_time' else ''
        panel.set_title(title + never_note, fontsize=9)
        panel.set_xlabel(xlabel, fontsize=8)
        panel.grid(True, which='both', alpha=0.3)
        if not panel.has_data():
            panel.text(0.5, 0.5, 'no data (no ok run has this metric)', ha='center', va='center',
                       transform=panel.transAxes, fontsize=8)
    handles, names = panels[0].get_legend_handles_labels()
    for panel in panels[1:]:
        h, n = panel.get_legend_handles_labels()
        for handle, name in zip(h, n):
            if name not in names:
                handles.append(handle)
                names.append(name)
    if handles:
        figure.legend(handles, names, loc='lower center', ncol=min(4, len(names)), fontsize=8,
                      frameon=False)
    figure.suptitle(f'{study.name}: metrics against {axis.name}', fontsize=11)
    figure.tight_layout(rect=(0, 0.06 if handles else 0, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)
    return path


def band_figure(study, rows, path):
    """Draw each controller's OTE percentile bands over time (one panel each); return `path`."""
    controllers = list(study.controllers)
    figure = Figure(figsize=(10.5, 3.4 * len(controllers)), dpi=DPI)
    FigureCanvasAgg(figure)
    panels = figure.subplots(len(controllers), 1, squeeze=False, sharex=True).ravel()
    duration = None
    for panel, controller in zip(panels, controllers):
        runs, values = bands(rows, controller)
        if values:
            bins = len(values[50])
            duration = duration or _duration(rows, controller)
            t = (np.arange(bins) + 0.5) * duration / bins
            panel.fill_between(t, values[5], values[95], alpha=0.2, color='C0', linewidth=0,
                               label='5-95 %')
            panel.fill_between(t, values[25], values[75], alpha=0.4, color='C0', linewidth=0,
                               label='25-75 %')
            panel.plot(t, values[50], color='C0', label='median')
            positive = values[5][values[5] > 0]
            if positive.size and values[95].max() / positive.min() > 30:
                panel.set_yscale('log')
            panel.legend(fontsize=8, loc='upper right')
        else:
            panel.text(0.5, 0.5, 'no full-length ok run', ha='center', va='center',
                       transform=panel.transAxes, fontsize=8)
        panel.set_title(f'{controller}: OTE over {runs} runs (mean per time bin)', fontsize=9)
        panel.set_ylabel('OTE (rad)', fontsize=8)
        panel.grid(True, which='both', alpha=0.3)
    panels[-1].set_xlabel('t (s)', fontsize=8)
    figure.suptitle(f'{study.name}: OTE percentile bands', fontsize=11)
    figure.tight_layout(rect=(0, 0, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)
    return path


def _duration(rows, controller):
    for row in rows:
        if row['controller'] == controller and row['status'] == 'ok':
            metrics = row['metrics']
            steps, end = metrics.get('steps'), metrics.get('end_time')
            if steps and end is not None:
                return end * steps / (steps - 1) if steps > 1 else end
    return 1.0


def write_summary(path, summary):
    """Write the per-controller statistics (OUT/summary.csv); return `path`."""
    fields = ('ok_runs', 'runs', 'never', 'mean', 'std') + tuple(f'p{q}' for q in PERCENTILES)
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(('controller', 'metric') + fields)
        for controller, metrics in summary.items():
            for metric, entry in metrics.items():
                writer.writerow([controller, metric] + [cell(entry[f]) for f in fields])
    return path


def _summary_lines(summary):
    lines = ['## Monte Carlo summary', '',
             'Over the ok runs of each controller: mean, standard deviation and percentiles '
             '(a settling time is over the runs that settled; `never`: those that did not). '
             'Also `summary.csv`.', '']
    header = ['controller', 'metric', 'runs', 'mean', 'std'] + [f'p{q}' for q in PERCENTILES]
    lines += ['| ' + ' | '.join(header) + ' |', '|' + ' --- |' * len(header)]
    labels = dict(SUMMARISED)
    for controller, metrics in summary.items():
        for metric, e in metrics.items():
            runs = f"{e['runs']}" + (f" ({e['never']} never)" if e['never'] else '')
            lines.append('| ' + ' | '.join(
                [controller, labels.get(metric, metric), runs, _fmt(e['mean']), _fmt(e['std'])]
                + [_fmt(e[f'p{q}']) for q in PERCENTILES]) + ' |')
    return lines + ['']


def _controller_text(inherited, overrides):
    parts = [f'`{k}` = {_fmt(v)}' for k, v in overrides.items()]
    if inherited and not overrides:
        return 'controller and filter parameters from its file'
    return ', '.join(parts) if parts else "the base file's parameters"


def write_report(study, outcome):
    """Write OUT/report.md and one figure per independent varied parameter; return their paths."""
    out = Path(outcome.out)
    rows = outcome.rows
    paths = {}
    for data in gather_axes(study, rows):
        safe = ''.join(ch if ch.isalnum() or ch in '._-' else '_' for ch in data.axis.name)
        paths[f'figure:{data.axis.name}'] = parameter_figure(study, data,
                                                             out / 'figures' / f'{safe}.png')
    summary = None
    if study.samples:
        summary = statistics(rows, list(study.controllers))
        paths['summary'] = write_summary(out / 'summary.csv', summary)
        paths['figure:OTE percentile bands'] = band_figure(study, rows,
                                                           out / 'figures' / 'ote_bands.png')
    counts = outcome.counts
    lines = [f'# Study `{study.name}`', '']
    if study.description:
        lines += [study.description, '']
    lines += [f'- base parameters: `{study.base}`',
              f"- runs: {outcome.total} ({', '.join(f'{counts[s]} {s}' for s in sorted(counts))})"
              + ('; **incomplete: run the same command again to finish it**'
                 if len(rows) < outcome.total else ''),
              f'- settling band {study.band:g} rad; steady-state window t >= {study.start:g} s'
              + (f"; every run's duration set to {study.duration:g} s (--duration)"
                 if study.duration else ''),
              '- controllers:']
    lines += [f'  - **{name}**: {_controller_text(*layers)}'
              for name, layers in study.controllers.items()]
    if study.fixed:
        lines.append('- the same for every run: '
                     + ', '.join(f'`{k}` = {_fmt(v)}' for k, v in study.fixed.items()))
    lines.append('- varied:')
    lines += [f'  - `{a.name}`: {a.describe()}' for a in study.axes]
    if study.samples:
        lines.append(f'- random draws: {study.samples} samples, seed {study.seed}')
    if outcome.engine:
        lines.append(f'- this session: {outcome.executed} runs on {outcome.engine} in '
                     f'{outcome.wall_time:.1f} s wall ({outcome.reused} were already done); '
                     'per-run wall times in `timings.csv`')
    for c in outcome.check:
        lines.append(f"- checked: run {c['run']} ({c['controller']}) as a graph against the "
                     f"batch: {'agree' if c['ok'] else 'DISAGREE'}, worst relative difference "
                     f"{c['worst_relative']:.2g} ({c['worst_metric'] or 'none'}); `check.csv`")
    lines += ['', 'The full table, with per-joint figures and final estimates, is `results.csv`; '
              "each run's parameter file is `runs/NNNN.yaml`.", '']
    if summary:
        lines += _summary_lines(summary)

    header = (['run', 'controller'] + [f'`{c}`' for c in study.columns] + ['status']
              + [t for _, t in TABLE])
    lines += ['## Results', '', '| ' + ' | '.join(header) + ' |', '|' + ' --- |' * len(header)]
    for row in itertools.islice(rows, MAX_TABLE_ROWS):
        metrics = row.get('metrics', {})
        cells = [str(row['index']), row['controller']]
        cells += [_fmt(row['point'].get(c)) for c in study.columns]
        cells += [row['status']] + [_fmt(metrics.get(m)) if metrics else '' for m, _ in TABLE]
        lines.append('| ' + ' | '.join(cells) + ' |')
    if len(rows) > MAX_TABLE_ROWS:
        lines.append(f'\n({len(rows) - MAX_TABLE_ROWS} more rows in `results.csv`)')
    failed = [f"- run {r['index']} ({r['controller']}, "
              + ', '.join(f'{k} = {_fmt(v)}' for k, v in r['point'].items())
              + f"): **{r['status']}**: {r['reason']}"
              for r in (rows if outcome.failed else ()) if r['status'] in FAILED]
    if failed:
        lines += ['', '## Runs that did not finish cleanly', '']
        lines += failed
    if any(k.startswith('figure:') for k in paths):
        lines += ['', '## Figures', '']
        for key, path in paths.items():
            if key.startswith('figure:'):
                title = key[7:] if key == 'figure:OTE percentile bands' else (
                    f'metrics against {key[7:]}')
                lines += [f'![{title}]({path.relative_to(out)})', '']
    report = out / 'report.md'
    report.write_text('\n'.join(lines).rstrip() + '\n', encoding='utf-8')
    paths['report'] = report
    return paths

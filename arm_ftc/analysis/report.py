"""
Reports on recorded runs: `arm-ftc report`, `arm-ftc compare` and `arm-ftc reproduce`.

* `report(bag, out)`   -- the metrics of one bag and its figures;
* `compare(bags, out)` -- metrics side by side and the OTE overlay;
* `reproduce(out)`     -- runs the paper's eight runs through the node graph, records a bag of
  each (OUT/bags/<name>) and writes OUT/report.md: per example the comparison table, which run
  has the lowest steady-state RMS OTE (computed, not assumed), the figures and each run's
  configuration as recorded in its bag.

A path that is not an arm_ftc bag raises `ReportError` (a ValueError) with a one-line message.
"""
from dataclasses import dataclass
import math
from pathlib import Path
import re
import sys
import time

from arm_ftc.analysis import figures
from arm_ftc.analysis.metrics import DEFAULT_BAND, DEFAULT_START, run_metrics

# The paper's runs (config/<name>.yaml), by example.
EXAMPLES = {
    'Example 1': ('example1_proposed', 'example1_baseline_case1', 'example1_baseline_case2',
                  'example1_baseline_case3'),
    'Example 2': ('example2_proposed', 'example2_baseline_case1', 'example2_baseline_case2',
                  'example2_baseline_case3'),
}
PAPER_RUNS = tuple(name for runs in EXAMPLES.values() for name in runs)
# The same runs with the arms from their URDFs (model urdf, through Pinocchio), and the full
# six-joint PUMA 560: `arm-ftc reproduce --runs urdf`.
URDF_EXAMPLES = {
    f'{example} from its URDF': tuple(name.replace('_', '_urdf_', 1) for name in names)
    for example, names in EXAMPLES.items()}
URDF_EXAMPLES['PUMA 560, six joints'] = tuple(
    f'puma560_six_{run}' for run in ('proposed', 'baseline_case1', 'baseline_case2',
                                     'baseline_case3'))
# Example 1 on both plant engines, the model's and MuJoCo's: `arm-ftc reproduce --runs mujoco`.
MUJOCO_EXAMPLES = {
    f'Example 1, {engine} plant': tuple(f'example1_{kind}_{run}' for run in (
        'proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3'))
    for engine, kind in (('model', 'urdf'), ('MuJoCo', 'mujoco'))}
RUN_SETS = {'paper': EXAMPLES, 'urdf': URDF_EXAMPLES, 'mujoco': MUJOCO_EXAMPLES}


class ReportError(ValueError):
    """A path that is not a readable arm_ftc bag; str() is the one line a user sees."""


def _one_line(text):
    return ' '.join(str(text).split())


@dataclass
class Run:
    """One recorded run, loaded: its trajectory, parameters, model and metrics."""

    bag: Path
    name: str
    trajectory: object
    parameters: dict
    parameters_yaml: str
    info: dict
    model: object
    metrics: object
    video_skipped: str = ''  # why `report(video=True)` wrote no video ('' when it did)

    @property
    def controller_label(self):
        """Return 'proposed' or 'baseline [case N]' (see `controller_label`)."""
        return controller_label(self.parameters, self.name)

    def figures(self, out, band, start, arm=True):
        """Draw this run's figures into `out`; with `arm` and a URDF model, the arm's too."""
        paths = figures.run_figures(self.trajectory, out, name=self.name,
                                    joint_names=self.model.joint_names,
                                    joint_units=self.metrics.joint_units,
                                    parameter_names=self.model.parameter_names,
                                    theta_true=self.model.theta, band=band, start=start)
        if arm and hasattr(self.model, 'skeleton'):
            from arm_ftc.analysis.arm import arm_figures
            paths.update(arm_figures(self.trajectory, self.model, out, name=self.name))
        return paths


def controller_label(parameters, name=''):
    """
    Name the controller of a run.

    'proposed' when a finite-time term is on, else 'baseline' (phi1 = phi2 = kappa1 = 0),
    followed by the case number that `name` carries (e.g. 'baseline case II').
    """
    finite = any(parameters.get(f'controller.{k}', 0) for k in ('phi1', 'phi2', 'kappa1'))
    label = 'proposed' if finite else 'baseline'
    case = re.search(r'case(\d+)', name)
    if case and not finite:
        label += ' case ' + _roman(int(case.group(1)))
    return label


def _roman(number):
    return {1: 'I', 2: 'II', 3: 'III', 4: 'IV', 5: 'V'}.get(number, str(number))


def load(bag, *, band=DEFAULT_BAND, start=DEFAULT_START, name=None):
    """Load a bag into a Run; ReportError if it is not a readable arm_ftc bag."""
    from arm_ftc.analysis.run import load_run, run_info, RunError
    from arm_ftc.bag.reader import bag_files, bag_metadata, BagError
    from arm_ftc.nodes.recorder import CONFIG_RECORD, TOPICS_RECORD
    from arm_ftc.parameters import ConfigError, from_parameter_file, make_run_model
    path = Path(bag)
    if not path.exists():
        raise ReportError(f'{bag}: no such file or directory')
    try:
        bag_files(path)
    except FileNotFoundError:
        raise ReportError(f'{bag}: not a bag (no .mcap file in it)') from None
    except BagError as error:  # a metadata.yaml that is not rosbag2's, or names a lost file
        raise ReportError(str(error)) from None
    try:
        records = bag_metadata(path)
    except BagError as error:  # says what is wrong, and what to do
        raise ReportError(str(error)) from None
    except Exception as error:  # mcap raises its own errors, struct.error, ... on a non-MCAP file
        raise ReportError(f'{bag}: not a readable MCAP bag ({_one_line(error)})') from None
    record = records.get(CONFIG_RECORD)
    if (record is None or 'parameters_yaml' not in record) and TOPICS_RECORD in records:
        raise ReportError(  # recorded by arm_ftc (it has the recorder's topic record)
            f"{bag}: a bag of arm_ftc without its {CONFIG_RECORD} metadata record (the run's "
            'parameters), lost to damage before `arm-ftc recover`; the report needs them')
    if record is None or 'parameters_yaml' not in record:
        raise ReportError(
            f'{bag}: no {CONFIG_RECORD} metadata record; not a bag recorded by arm_ftc')
    try:
        text = record['parameters_yaml']
        parameters = from_parameter_file(text)
        description = robot_description(path)
        try:
            model = make_run_model(parameters, description)
        except ConfigError as error:
            if description is None:
                raise
            raise ReportError(f"{bag}: its robot_description is not the arm of the run's "
                              f'parameters ({_one_line(error)}): the bag holds two runs; record '
                              'the run again') from None
        trajectory = load_run(path)
    except ReportError:
        raise
    except BagError as error:
        raise ReportError(str(error)) from None
    except RunError as error:
        raise ReportError(f'{bag}: {error}') from None
    except Exception as error:
        raise ReportError(f'{bag}: cannot read the run ({_one_line(error)})') from None
    if len(trajectory.t) == 0:
        raise ReportError(f'{bag}: the bag holds no complete step')
    if list(model.joint_names) != trajectory.joint_names:
        raise ReportError(
            f'{bag}: its robot_description is of another arm than its joint_states (joints '
            f'{_names(model.joint_names)} against {_names(trajectory.joint_names)}): the bag '
            'holds two runs; record the run again')
    try:
        info = dict(run_info(path))
    except Exception as error:  # a run_info.yaml that is not the runner's
        raise ReportError(f'{bag}: its run_info.yaml cannot be read ({_one_line(error)}); move '
                          'it away') from None
    kept_apart = kept_apart_counts(path)
    if kept_apart:
        info['kept_apart'] = kept_apart
    name = name or (path.name if path.is_dir() else path.stem)
    # Free-running, a node skips the steps it falls behind on: rows missing there are no gap.
    lockstep = parameters.get('lockstep', True) is not False
    metrics = run_metrics(trajectory, band=band, start=start, name=name,
                          joint_names=model.joint_names, parameter_names=model.parameter_names,
                          run_info=info, model=parameters.get('model', ''),
                          joint_units=getattr(model, 'joint_units', ()),
                          period=parameters['control_period'] if lockstep else None,
                          engine=engine_label(parameters))
    metrics.partial = partial_run(metrics, info, parameters)
    return Run(path, name, trajectory, parameters, text, info, model, metrics)


def _names(names, most=6):
    """Return a list of names for a message, cut after `most`."""
    names = list(names)
    shown = ', '.join(names[:most]) + (f', ... ({len(names)} in all)' if len(names) > most else '')
    return f'[{shown}]'


def partial_run(metrics, info, parameters):
    """
    Return why the bag holds only part of its run ('' when it holds all of it or faulted).

    The runner's run_info.yaml names the signal that interrupted a run; a bag without the
    configured number of steps from step 0 (recovered, or cut) is partial too, in lockstep (a
    free-running node skips steps). A run that faulted stopped early: the STOPPED row says so.
    """
    period, duration = parameters['control_period'], parameters['duration']
    configured = int(round(duration / period))
    if metrics.stop_reason or info.get('fault'):
        return ''
    if info.get('interrupted'):
        return (f"interrupted by {info['interrupted']} after {info.get('steps', metrics.steps)} "
                f'of {configured} steps ({duration:g} s)')
    if metrics.steps < configured and parameters.get('lockstep', True) is not False:
        return (f"the bag holds {metrics.steps} of the run's {configured} steps (t = "
                f'{metrics.start_time:.6g} .. {metrics.end_time:.6g} s of {duration:g} s): a '
                'recovered or cut recording')
    return ''


def engine_label(parameters):
    """Name the plant's engine of a run: 'model', or e.g. 'mujoco RK4'."""
    engine = parameters.get('plant.engine', 'model')
    if engine == 'mujoco':
        engine += ' ' + parameters.get('plant.mujoco.integrator', 'RK4')
    return engine


def kept_apart_counts(bag):
    """Return {topic: count} of the messages the recorder filed under no step (nodes.recorder)."""
    from arm_ftc.bag.reader import bag_topics
    from arm_ftc.nodes.recorder import REJECTED
    return {name: info['message_count'] for name, info in bag_topics(bag).items()
            if name.endswith(REJECTED)}


def robot_description(bag):
    """Return the URDF the plant published on robot_description; None for a closed form."""
    from arm_ftc import topics
    from arm_ftc.analysis.run import recorded_names
    from arm_ftc.bag.reader import bag_topics, read_bag
    name = recorded_names(bag).get(topics.ROBOT_DESCRIPTION.name,
                                   '/' + topics.ROBOT_DESCRIPTION.name)
    if name not in bag_topics(bag):
        return None
    return next((m.message.data for m in read_bag(bag, [name])), None)


# ------------------------------------------------------------------------------ formatting
def fmt(value, unit='', digits=4):
    """Format to `digits` significant digits with a unit; 'n/a' for None/NaN, 'never' for inf."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    if isinstance(value, float) and math.isinf(value):
        return 'never' if value > 0 else '-inf'
    text = f'{value:.{digits}g}'
    return f'{text} {unit}'.rstrip()


def _settling(m):
    return fmt(m.settling_time, 's') if m.settled else f"never (> {fmt(m.end_time, 's')})"


def _speed(m):
    wall = m.wall
    if not wall.get('wall_time_s'):
        return 'n/a'
    text = f"{wall['wall_time_s']:.3g} s wall, {fmt(wall.get('steps_per_second'), 'steps/s')}"
    if 'real_time_factor' in wall:
        text += f", real-time factor {wall['real_time_factor']:.3g}"
    if wall.get('executor'):
        text += f", {wall['executor']}"
    return text


def format_run(m):
    """Format the human-readable metrics table of one run."""
    header = (f"{m.name}  (model {m.model or '?'}, plant engine {m.engine or 'model'}, "
              f'{m.steps} steps, t = {m.start_time:.4g} .. {m.end_time:.4g} s)')
    rows = [('run', header)]
    if m.partial:
        rows.append(('PARTIAL', m.partial))
    if m.gaps:
        rows.append(('MISSING STEPS', '; '.join(
            f't = {first:.6g} .. {last:.6g} s ({count} steps)' for first, last, count in m.gaps)
            + ': the metrics cover the steps the bag holds, not the steps in a gap'))
    if m.stop_reason or m.wall.get('fault'):
        rows.append(('STOPPED', f'after step {m.steps - 1} (t = {m.end_time:.6g} s), the last '
                     f"the bag holds whole: {m.stop_reason or m.wall.get('fault')}"))
    rejected = [f'{count} by the {node}' for node, count in m.wall.get('rejected', {}).items()]
    rejected += [f'{count} kept apart on {topic}'
                 for topic, count in m.wall.get('kept_apart', {}).items()]
    if rejected:
        rows.append(('rejected messages', '; '.join(rejected)))
    unit = m.ote_unit
    rows += [
        (f'settling time (band {m.band:g} {unit})', _settling(m)),
        ('max OTE (whole run)', fmt(m.max_ote, unit)),
        ('final OTE', fmt(m.final_ote, unit)),
        (f'steady RMS OTE (t >= {m.start:g} s)', fmt(m.steady_rms, unit)),
        (f'steady max OTE (t >= {m.start:g} s)', fmt(m.steady_max, unit)),
    ]
    if ' and ' in unit:
        prismatic = [j for j, u in zip(m.joint_names, m.joint_units) if u == 'm']
        rows.append(('  note', f"OTE mixes rad and m: {', '.join(prismatic)} "
                               f"{'is' if len(prismatic) == 1 else 'are'} prismatic (m)"))
    if not m.steady_complete:
        rows.append(('  note', m.steady_note))
    rows.append(('wall clock', _speed(m)))
    width = max(len(r[0]) for r in rows)
    lines = [f'{k:<{width}}  {v}' for k, v in rows]
    joints = [('', m.joint_names), ('unit', m.joint_units or ['rad'] * len(m.joint_names)),
              (f'RMS error t >= {m.start:g} s', m.joint_rms),
              ('peak |tau| (N m)', m.tau_peak), ('RMS tau (N m)', m.tau_rms),
              ('peak |psi| (N m)', m.psi_peak), ('RMS psi (N m)', m.psi_rms)]
    per_joint = [(k, [v if isinstance(v, str) else fmt(v) for v in values])
                 for k, values in joints]
    lines += ['', 'per joint'] + _grid(per_joint)
    theta = [('', list(m.theta_hat_final)),
             ('value', [fmt(v) for v in m.theta_hat_final.values()])]
    lines += ['', 'final theta^'] + _grid(theta)
    return '\n'.join(lines)


def _grid(rows):
    """Lay out (row label, [cells]) as a plain-text table with aligned columns."""
    columns = max(len(cells) for _, cells in rows)
    label_width = max(len(label) for label, _ in rows)
    widths = [max(len(cells[i]) for _, cells in rows if i < len(cells)) for i in range(columns)]
    return ['  ' + f'{label:<{label_width}}  '
            + '  '.join(f'{c:>{w}}' for c, w in zip(cells, widths))
            for label, cells in rows]


COMPARE_ROWS = (
    ('controller', lambda r: r.controller_label),
    ('settling time', lambda r: _settling(r.metrics)),
    ('steady RMS OTE', lambda r: fmt(r.metrics.steady_rms, r.metrics.ote_unit)),
    ('steady max OTE', lambda r: fmt(r.metrics.steady_max, r.metrics.ote_unit)),
    ('max OTE', lambda r: fmt(r.metrics.max_ote, r.metrics.ote_unit)),
    ('final OTE', lambda r: fmt(r.metrics.final_ote, r.metrics.ote_unit)),
    ('peak |tau|', lambda r: fmt(r.metrics.peak_tau, 'N m')),
    ('peak |psi|', lambda r: fmt(r.metrics.peak_psi, 'N m')),
    ('steps', lambda r: str(r.metrics.steps)),
    ('steps/s', lambda r: fmt(r.metrics.wall.get('steps_per_second'))),
)


def format_compare(runs):
    """Format the metrics of several runs side by side (one column per run)."""
    m = runs[0].metrics
    rows = [('', [r.name for r in runs])]
    rows += [(label, [get(r) for r in runs]) for label, get in COMPARE_ROWS]
    lines = [f'band {m.band:g} rad, steady-state window t >= {m.start:g} s'] + _grid(rows)
    best = lowest_steady_rms(runs)
    lines.append('')
    if best:
        lines.append(f"lowest steady RMS OTE: {best.name} ({fmt(best.metrics.steady_rms, 'rad')})")
    else:
        lines.append(f'lowest steady RMS OTE: n/a (no run reaches t = {m.start:g} s)')
    return '\n'.join(lines)


def lowest_steady_rms(runs):
    """Return the run with the lowest steady-state RMS OTE, or None if no run has one."""
    candidates = [r for r in runs
                  if r.metrics.steady_complete and math.isfinite(r.metrics.steady_rms)]
    return min(candidates, key=lambda r: r.metrics.steady_rms) if candidates else None


def unique_names(bags):
    """Run labels from bag names; parents are prepended where two bags share a name."""
    paths = [Path(b) for b in bags]
    names = [p.name if p.is_dir() else p.stem for p in paths]
    for i, name in enumerate(names):
        if names.count(name) > 1:
            names = [f'{p.parent.name}/{n}' if n == name else n for p, n in zip(paths, names)]
    return names


# ------------------------------------------------------------------------------ commands
def report(bag, out=None, *, band=DEFAULT_BAND, start=DEFAULT_START, video=False):
    """
    Compute the metrics and draw the figures of one bag; return (Run, {kind: png path}).

    The figures go to `out`, by default BAG/report. With `video`, the run rendered by MuJoCo
    too (analysis.video, {'video': gif path}); where it cannot be made, the rest is written and
    Run.video_skipped says why.
    """
    run = load(bag, band=band, start=start)
    if out is not None:
        out = Path(out)
    else:
        out = (run.bag if run.bag.is_dir() else run.bag.parent) / 'report'
    paths = run.figures(out, band, start)
    if video:
        from arm_ftc.analysis.video import FILE_NAME, render_video, VideoError
        try:
            paths['video'] = render_video(run, out / FILE_NAME)
        except VideoError as error:
            run.video_skipped = str(error)
        except Exception as error:  # the video is optional: it never fails the report
            run.video_skipped = f'MuJoCo rendering failed ({_one_line(error)})'
    return run, paths


def compare(bags, out=None, *, band=DEFAULT_BAND, start=DEFAULT_START):
    """Compute the metrics of several bags and their OTE overlay; return ([Run], png path)."""
    if not bags:
        raise ReportError('give at least one bag')
    runs = [load(b, band=band, start=start, name=n) for b, n in zip(bags, unique_names(bags))]
    if out is not None:
        path = Path(out) / 'ote_compare.png'
    else:  # one parent may hold several comparisons: each set of runs has its own figure
        path = Path(bags[0]).resolve().parent / 'compare' / f'{comparison_name(runs)}.png'
    if len(runs) <= 3:
        title = 'Output tracking error: ' + ', '.join(r.name for r in runs)
    else:
        title = 'Output tracking error'
    path = figures.compare_figure([(r.name, r.trajectory) for r in runs], path, title=title,
                                  band=band)
    return runs, path


def comparison_name(runs):
    """Return a file name for the comparison of `runs`: their names, or a digest of long lists."""
    import hashlib
    names = '_vs_'.join(re.sub(r'[^A-Za-z0-9_.-]', '_', r.name) for r in runs)
    if len(names) > 100:
        names = names[:90] + '_' + hashlib.sha1(names.encode()).hexdigest()[:8]
    return f'ote_{names}'


def config_directory():
    """
    Find the paper's parameter files.

    The checkout's config/ comes first, then the installed share/arm_ftc/config.
    """
    here = Path(__file__).resolve().parents[2] / 'config'
    candidates = [here] + [Path(p) / 'share' / 'arm_ftc' / 'config'
                           for p in (sys.prefix, sys.base_prefix)]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('arm_ftc')) / 'config')
    except Exception:  # not installed through ament, or ament_index not importable
        pass
    for candidate in candidates:
        if all((candidate / f'{name}.yaml').is_file() for name in PAPER_RUNS):
            return candidate
    raise ReportError(
        "cannot find the paper's parameter files (config/example1_proposed.yaml ...)")


class Progress:
    """'run i of N name: step s/S (p %)' on a stream; rewritten in place on a terminal."""

    def __init__(self, total, stream=None):
        self.total, self.stream = total, stream or sys.stderr
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.index, self.name, self.shown = 0, '', -1

    def start(self, index, name):
        """Announce run `index`, called `name`."""
        self.index, self.name, self.shown = index, name, -1
        self._write(f'run {index} of {self.total} {name}: starting', final=not self.tty)

    def __call__(self, step, steps):
        """Show that the current run is at `step` of `steps`."""
        percent = 100.0 * step / max(steps, 1)
        text = (f'run {self.index} of {self.total} {self.name}: step {step}/{steps} '
                f'({percent:5.1f} %)')
        if self.tty:
            self._write(text)
        elif int(percent // 25) > self.shown:  # a log file gets a line per quarter, not per call
            self.shown = int(percent // 25)
            self._write(text, final=True)

    def done(self, summary):
        """End the current run's line with `summary`."""
        self._write(f'run {self.index} of {self.total} {self.name}: {summary}', final=True)

    def _write(self, text, final=False):
        if self.tty:
            self.stream.write('\r\033[K' + text + ('\n' if final else ''))
        else:
            self.stream.write(text + '\n')
        self.stream.flush()


def reproduce(out, *, duration=None, band=DEFAULT_BAND, start=DEFAULT_START, config_dir=None,
              executor='events', stream=None, runs=None, examples=EXAMPLES):
    """
    Run the runs of `examples` (the paper's), record them under OUT/bags/<name>, write a report.

    Returns (path of report.md, {name: Run}, {name: fault text or ""}).
    """
    from arm_ftc.runner import run_graph
    out = Path(out)
    runs = tuple(name for names in examples.values() for name in names) if runs is None else runs
    config_dir = Path(config_dir) if config_dir is not None else config_directory()
    overrides = {'duration': float(duration)} if duration is not None else {}
    progress = Progress(len(runs), stream)
    loaded, faults = {}, {}
    started = time.perf_counter()
    for i, name in enumerate(runs, 1):
        progress.start(i, name)
        bag = out / 'bags' / name
        result = run_graph(config_dir / f'{name}.yaml', overrides, output=bag, overwrite=True,
                           executor=executor, progress=progress)
        faults[name] = result.fault
        progress.done(result.summary())
        try:
            loaded[name] = load(bag, band=band, start=start)
        except ReportError as error:  # e.g. a fault before the first step: report it, go on
            faults[name] = f"{result.fault or 'no data'}; not analysed: {error}"
    total = time.perf_counter() - started
    path = write_reproduce_report(out, loaded, faults, duration=duration, band=band, start=start,
                                  total_wall=total, examples=examples)
    return path, loaded, faults


# ------------------------------------------------------------------------------ report.md
def _markdown_table(header, rows):
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(' --- ' for _ in header) + '|']
    lines += ['| ' + ' | '.join(str(c).replace('|', '\\|') for c in row) + ' |' for row in rows]
    return lines


def _gains(parameters):
    keys = ('k1', 'k2', 'phi1', 'phi2', 'kappa1')
    return ', '.join(f"{k} {parameters.get('controller.' + k, float('nan')):g}" for k in keys)


def verdict(example, runs, start):
    """Say in plain words which run of `example` has the lowest steady-state RMS OTE."""
    best = lowest_steady_rms(runs)
    if best is None:
        return (f'**No run of {example} reaches t = {start:g} s, so there is no steady-state RMS '
                f'to compare** (rerun with a longer duration or an earlier --start).')
    text = (f'**Lowest steady-state RMS OTE in {example}: `{best.name}` '
            f"({best.controller_label}), {fmt(best.metrics.steady_rms, 'rad')}.**")
    proposed = [r for r in runs if r.controller_label == 'proposed' and r.metrics.steady_complete]
    others = [r for r in runs if r is not best and r.metrics.steady_complete]
    if best.controller_label == 'proposed' and others:
        runner_up = min(others, key=lambda r: r.metrics.steady_rms)
        ratio = _ratio(runner_up.metrics.steady_rms, best.metrics.steady_rms)
        text += (' The proposed controller wins here: the best of the other runs, '
                 f'`{runner_up.name}` ({runner_up.controller_label}), has '
                 f"{fmt(runner_up.metrics.steady_rms, 'rad')}, {ratio} the proposed one's.")
    elif proposed:
        p = proposed[0]
        ratio = _ratio(p.metrics.steady_rms, best.metrics.steady_rms)
        text += (' The proposed controller does **not** have the lowest steady-state RMS in this '
                 f"example: `{p.name}` has {fmt(p.metrics.steady_rms, 'rad')}, "
                 f'{ratio} that of {best.controller_label}. We report this gap as measured.')
    return text


def _ratio(a, b):
    return f'{a / b:.3g} times' if b > 0 else 'infinitely many times'


def write_reproduce_report(out, loaded, faults, *, duration=None, band=DEFAULT_BAND,
                           start=DEFAULT_START, total_wall=None, examples=EXAMPLES):
    """
    Write OUT/report.md and its figures (OUT/figures) for the runs `reproduce` made.

    `loaded` is {name: Run} of the runs that could be read back, `faults` {name: fault text}.
    """
    out = Path(out)
    figure_dir = out / 'figures'
    lines = ['# Reproduction of Meng, Zhao and Yu (2019): adaptive finite-time command-filtered '
             'backstepping with backlash', '']
    lines += [f"Generated by `arm-ftc reproduce` on {time.strftime('%Y-%m-%d %H:%M:%S')}. "
              'Each run went through the node graph (lockstep) and was recorded to a bag under '
              '`bags/<run>`; every figure below is computed from those bags.', '']
    if duration is not None:
        length = f"overridden to {format(duration, 'g')} s for every run (the paper runs 20 s)"
    else:
        length = 'as configured (20 s, as in the paper)'
    lines += ['* OTE = ||q - xd|| (rad). Settling time: first time after which OTE stays within '
              f'{band:g} rad. Steady-state figures: over t >= {start:g} s.',
              f'* Duration: {length}.']
    if total_wall is not None:
        lines.append(f'* Wall-clock time of the {len(loaded)} runs (simulation, recording and '
                     f'reading the bags back; figures not included): {total_wall:.1f} s.')
    lines.append('')
    groups = [(example, [loaded[n] for n in names if n in loaded])
              for example, names in examples.items()]
    missing = [n for n in faults if n not in loaded]
    groups = [(e, runs) for e, runs in groups if runs]
    if missing:
        lines += ['> **Runs that could not be analysed:** '
                  + '; '.join(f'`{n}`: {faults[n]}' for n in missing), '']
    lines += ['## Summary', '']
    for example, runs in groups:
        lines.append('* ' + verdict(example, runs, start))
    lines.append('')
    for example, runs in groups:
        slug = re.sub('[^a-z0-9]', '', example.lower())
        model = runs[0].parameters.get('model', '?')
        engines = ', '.join(sorted({r.metrics.engine for r in runs}))
        lines += [f'## {example} (model `{model}`, plant engine `{engines}`)', '']
        header = ['run', 'controller', 'gains', f'settling time (band {band:g} rad)',
                  f'steady RMS OTE (t >= {start:g} s)', f'max OTE (t >= {start:g} s)',
                  'max OTE (all t)', 'peak abs(tau)', 'steps/s']
        rows = [[f'`{r.name}`', r.controller_label, _gains(r.parameters), _settling(r.metrics),
                 fmt(r.metrics.steady_rms, 'rad'), fmt(r.metrics.steady_max, 'rad'),
                 fmt(r.metrics.max_ote, 'rad'), fmt(r.metrics.peak_tau, 'N m'),
                 fmt(r.metrics.wall.get('steps_per_second'))] for r in runs]
        lines += _markdown_table(header, rows) + ['']
        lines += [verdict(example, runs, start), '']
        for r in runs:
            fault = faults.get(r.name) or r.metrics.stop_reason
            if fault:
                lines += [f'> **`{r.name}` stopped early: {fault}** '
                          '(metrics cover the steps recorded).', '']
        title = f'{example}: output tracking error'
        if example in EXAMPLES:
            title += f" (Fig {7 if slug == 'example1' else 9} of the paper)"
        overlay = figures.compare_figure(
            [(r.name, r.trajectory) for r in runs], figure_dir / f'{slug}_ote_compare.png',
            title=title, band=band)
        lines += [f'![{example}: OTE of every run]({overlay.relative_to(out).as_posix()})', '']
        for r in runs:
            lines += [f'### `{r.name}` ({r.controller_label})', '']
            paths = r.figures(figure_dir / r.name, band, start,
                              arm=r.controller_label == 'proposed')
            captions = {'tracking': 'q against xd', 'theta_hat': 'theta^',
                        'filter': 'alpha1 against x2c', 'ote': 'OTE', 'torque': 'tau and psi',
                        'arm': 'the arm and its reference pose',
                        'arm_animation': 'the run, animated'}
            lines += [f'Settling {_settling(r.metrics)}, '
                      f"steady RMS OTE {fmt(r.metrics.steady_rms, 'rad')}, "
                      f"peak abs(tau) {fmt(r.metrics.peak_tau, 'N m')}. "
                      f'Wall clock: {_speed(r.metrics)}.', '']
            images = [f'![{r.name}: {captions[k]}]({p.relative_to(out).as_posix()})'
                      for k, p in paths.items()]
            if r.controller_label == 'proposed':
                lines += images[:1] + [''] + [' '.join(images[1:]), '']
            else:
                lines += ['<details><summary>Figures</summary>',
                          '', ' '.join(images), '', '</details>', '']
            lines += ['<details><summary>Configuration (parameter YAML recorded in the bag)'
                      '</summary>', '',
                      '```yaml', r.parameters_yaml.rstrip(), '```', '', '</details>', '']
    path = out / 'report.md'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path

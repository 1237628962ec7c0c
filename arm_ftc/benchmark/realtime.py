"""
Free-running at real_time_factor 1.0: the share of steps the graph's nodes skip.

    python -m arm_ftc.benchmark.realtime [CONFIG] [--duration S] [--repeats N]

With `lockstep: false` the plant steps on a wall-clock timer and holds the latest torque; a node
that falls behind answers the newest input and skips the ones before it (docs/design.md,
"Free-running"). A step skipped is a step of the plant whose joint state the controller never
answered, so the figure is, per run, the largest of the nodes' skipped counts over the plant's
steps. Measured for the one-process graph with recording (`runner.run_graph`, as `arm-ftc sim`
runs it; the counts are RunResult.skipped) and for one node per process (the five node
processes of `arm-ftc bench`, which runs both; the counts are the recorder's, in the bag's
run_info.yaml), with
the load average before each run beside it: a free-running graph shares the cores with whatever
else runs, so its skips say as much about the machine as about the code.
"""
import argparse
import os
from pathlib import Path
import sys
import tempfile

from arm_ftc.benchmark.output import log, print_and_save
import yaml

FREE_RUNNING = {'lockstep': False, 'real_time_factor': 1.0}
TARGET = 0.01  # skipped share, one process, at a load average <= 2


def _late(factor):
    """Return the share of the clock's periods the plant made no step in: 1 - achieved / asked."""
    return None if factor is None else max(0.0, 1.0 - factor / FREE_RUNNING['real_time_factor'])


def _share(steps, skipped):
    counts = [c for c in skipped.values() if c is not None]
    return (max(counts) / steps) if steps and counts else None


def one_process(config_path, duration, output):
    """Run the one-process graph free-running; return its steps, skipped counts and share."""
    from arm_ftc.runner import run_graph
    load = os.getloadavg()[0]
    result = run_graph(config_path, dict(FREE_RUNNING, duration=duration), output=output,
                       overwrite=True)
    skipped = dict(result.skipped)
    return {'load_average': load, 'steps': result.steps, 'skipped': skipped,
            'share': _share(result.steps, skipped),
            'real_time_factor': result.real_time_factor,
            'late': _late(result.real_time_factor),
            'problem': result.fault or result.interrupted or ''}


def from_run_info(bag, load, problem=''):
    """Return the figures of a run of one node per process, from its bag's run_info.yaml."""
    try:
        info = yaml.safe_load((Path(bag) / 'run_info.yaml').read_text())
    except (OSError, yaml.YAMLError) as error:
        return {'load_average': load, 'steps': None, 'skipped': {}, 'share': None,
                'late': None, 'problem': f'no run_info.yaml: {error}; {problem}'}
    skipped = dict(info.get('skipped_steps') or {})
    steps = info.get('steps')
    return {'load_average': load, 'steps': steps, 'skipped': skipped,
            'share': _share(steps, skipped), 'real_time_factor': info.get('real_time_factor'),
            'late': _late(info.get('real_time_factor')), 'problem': problem}


def measure(config_path, duration=5.0, repeats=3, work=None, processes=None, log=None):
    """
    Alternate one-process and (with `processes`) per-process runs; return a dict for JSON.

    processes(config_path, duration, work) runs one node per process free-running
    (`FREE_RUNNING`) and returns `from_run_info` of its bag (arm_ftc.benchmark.run has the
    processes' machinery).
    """
    log = log or (lambda text: None)
    work = Path(work or tempfile.mkdtemp(prefix='arm_ftc_bench_realtime_'))
    config_path = Path(config_path).resolve()  # the node processes run in other directories
    runs = {'one_process': []} | ({'processes': []} if processes is not None else {})
    for repeat in range(repeats):
        for placement in runs:
            where = work / f'{placement}_{repeat}'
            run = (one_process(config_path, duration, where) if placement == 'one_process'
                   else processes(config_path, duration, where))
            runs[placement].append(run)
            share = '-' if run['share'] is None else f"{100 * run['share']:.2f} %"
            factor = run.get('real_time_factor')
            log(f'[bench realtime] {placement} {repeat + 1}/{repeats}: skipped {share} of '
                f"{run['steps']} steps, real-time factor {factor or float('nan'):.2f}, at load "
                f"{run['load_average']:.2f} {run['problem']}")
    result = {'config': str(config_path), 'duration_s': duration, 'repeats': repeats,
              'cpus': os.cpu_count(), 'target_share_one_process': TARGET}
    for placement, values in runs.items():
        shares = sorted(r['share'] for r in values if r['share'] is not None)
        late = sorted(r['late'] for r in values if r.get('late') is not None)
        result[placement] = {
            'runs': values,
            'median_share': shares[len(shares) // 2] if shares else None,
            'median_late': late[len(late) // 2] if late else None,
            'max_load_average': max(r['load_average'] for r in values),
        }
    return result


def _percent(share):
    return '-' if share is None else f'{100 * share:.2f} %'


def format_result(result):
    lines = []
    for placement in ('one_process', 'processes'):
        if placement not in result:
            continue
        section = result[placement]
        runs = ', '.join(f"{_percent(r['share'])} skipped, {_percent(r.get('late'))} late at "
                         f"load {r['load_average']:.1f}" for r in section['runs'])
        lines.append(f"{placement.replace('_', ' ')}, real_time_factor 1.0: median "
                     f"{_percent(section['median_share'])} of steps skipped, "
                     f"{_percent(section['median_late'])} of periods late ({runs})")
    lines.append(f'target: under {100 * TARGET:g} % one-process at load <= 2; '
                 f"{result['repeats']} runs of {result['duration_s']:g} s, {result['cpus']} CPUs")
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m arm_ftc.benchmark.realtime',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('config', nargs='?', help='parameter file (default: Example 1)')
    parser.add_argument('--duration', type=float, default=5.0, help='simulated s per run')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--json', help='write the figures to this file')
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.duration <= 0:
        print('arm_ftc.benchmark.realtime: --repeats must be >= 1 and --duration > 0',
              file=sys.stderr)
        return 2
    config = args.config
    if config is None:
        from arm_ftc.analysis.report import config_directory
        config = config_directory() / 'example1_proposed.yaml'
    result = measure(config, args.duration, args.repeats,
                     log=log)
    print_and_save(result, format_result(result), args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
The six-joint arm's time per step beside the two-joint one's, measured side by side.

    python -m arm_ftc.benchmark.urdf [--duration S] [--repeats N] [--json FILE]

Targets (h = 1 ms): the six-joint one-process graph with recording takes at most 2.5 times its
own core loop's time per step, and at most 3 times the two-joint graph's. Each repeat runs, in
an order that rotates between repeats, the core loop (`blocks.simulate`) and the one-process
graph with recording (`runner.run_graph(..., output=)`, as `arm-ftc sim` runs it) of both
configurations; every ratio is taken within one repeat, and the median over repeats is
reported, so a noisy machine shifts both sides of a ratio alike.
"""
from pathlib import Path
import statistics
import sys
import tempfile
import time

from arm_ftc.benchmark.output import run_arm_bench

SIX_JOINTS = 'puma560_six_proposed'
TWO_JOINTS = 'example1_proposed'
TARGETS = {
    'six_graph_to_six_core': 2.5,
    'six_graph_to_two_graph': 3.0,
}


def _config_path(config_dir, name):
    return Path(config_dir) / f'{name}.yaml'


def time_core(path, duration):
    """Seconds per step of the ROS-free closed loop."""
    from arm_ftc.blocks import simulate
    from arm_ftc.parameters import load_config
    config = load_config(path, {'duration': duration})
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    if trajectory.stop_reason:
        raise RuntimeError(f'{path}: {trajectory.stop_reason}')
    return wall / len(trajectory.t)


def time_graph(path, duration, output):
    """Seconds per step of the one-process graph, recording a bag into `output`."""
    from arm_ftc.runner import run_graph
    result = run_graph(path, {'duration': duration}, output=output, overwrite=True)
    if result.fault or result.interrupted:
        raise RuntimeError(f'{path}: {result.fault or result.interrupted}')
    return result.wall_time / result.steps


def measure(config_dir=None, duration=5.0, repeats=3, work=None):
    """Time per step of core and graph for both arms, and the ratios; a dict for JSON."""
    from arm_ftc.analysis.report import config_directory
    config_dir = Path(config_dir) if config_dir is not None else config_directory()
    work = Path(work or tempfile.mkdtemp(prefix='arm_ftc_bench_urdf_'))
    kinds = [('six', 'core'), ('six', 'graph'), ('two', 'core'), ('two', 'graph')]
    paths = {'six': _config_path(config_dir, SIX_JOINTS),
             'two': _config_path(config_dir, TWO_JOINTS)}
    runs = {kind: [] for kind in kinds}
    ratios = {name: [] for name in TARGETS}
    for repeat in range(repeats):
        order = kinds[repeat % len(kinds):] + kinds[:repeat % len(kinds)]
        per_step = {}
        for arm, loop in order:
            if loop == 'core':
                per_step[arm, loop] = time_core(paths[arm], duration)
            else:
                per_step[arm, loop] = time_graph(paths[arm], duration,
                                                 work / f'{arm}_graph_{repeat}')
            runs[arm, loop].append(per_step[arm, loop])
        six_graph = per_step['six', 'graph']
        ratios['six_graph_to_six_core'].append(six_graph / per_step['six', 'core'])
        ratios['six_graph_to_two_graph'].append(six_graph / per_step['two', 'graph'])
    result = {
        'duration_s': duration, 'repeats': repeats,
        'configs': {'six': SIX_JOINTS, 'two': TWO_JOINTS},
        'time_per_step_us': {f'{arm}_{loop}': 1e6 * statistics.median(values)
                             for (arm, loop), values in runs.items()},
        'runs_time_per_step_us': {f'{arm}_{loop}': [1e6 * v for v in values]
                                  for (arm, loop), values in runs.items()},
        'ratios': {name: statistics.median(values) for name, values in ratios.items()},
        'runs_ratios': ratios,
    }
    result['targets_met'] = {name: result['ratios'][name] <= limit
                             for name, limit in TARGETS.items()}
    return result


def format_result(result):
    """Format the figures as a plain-text table, the targets beside them."""
    per_step = result['time_per_step_us']
    lines = [f"{'':<28}{'us/step':>10}{'steps/s':>10}"]
    for key, label in (('six_core', 'six joints, core loop'), ('six_graph', 'six joints, graph'),
                       ('two_core', 'two joints, core loop'), ('two_graph', 'two joints, graph')):
        lines.append(f'{label:<28}{per_step[key]:>10.1f}{1e6 / per_step[key]:>10.0f}')
    for name, limit in TARGETS.items():
        met = 'met' if result['targets_met'][name] else 'NOT met'
        runs = ', '.join(f'{r:.2f}' for r in result['runs_ratios'][name])
        ratio = result['ratios'][name]
        lines.append(f'{name}: {ratio:.2f} (target <= {limit}, {met}; runs {runs})')
    return '\n'.join(lines)


def main(argv=None):
    """Time the arms and print the figures; exit 1 when a target is not met."""
    return run_arm_bench('arm_ftc.benchmark.urdf', __doc__.splitlines()[0], 5.0,
                         measure, format_result, argv)


if __name__ == '__main__':
    sys.exit(main())

"""
The MuJoCo plant's time per step beside the model plant's, and its graph beside its core loop.

    python -m arm_ftc.benchmark.mujoco [--duration S] [--repeats N] [--json FILE]

Per arm (the two-link of example1_urdf_proposed and the six-joint PUMA of
puma560_six_proposed), each repeat times the plant alone (`step` over the same torque sequence,
the model engine's Plant and MujocoPlant, RK4 at the configuration's substeps), then the
six-joint arm's ROS-free core loop (`blocks.simulate`) and its one-process graph with recording
(`runner.run_graph(..., output=)`), both with plant.engine mujoco. The order rotates between
repeats, ratios are taken within a repeat and the medians reported. Target: the graph with the
MuJoCo engine takes at most 2.5 times its own core loop's time per step.
"""
from pathlib import Path
import statistics
import sys
import tempfile
import time

from arm_ftc.benchmark.output import run_arm_bench

ARMS = {'two': 'example1_urdf_proposed', 'six': 'puma560_six_proposed'}
GRAPH_ARM = 'six'
MUJOCO = {'plant.engine': 'mujoco'}
TARGETS = {'mujoco_graph_to_mujoco_core': 2.5}


def _config(config_dir, arm, duration, engine):
    from arm_ftc.parameters import load_config
    return load_config(Path(config_dir) / f'{ARMS[arm]}.yaml',
                       {'duration': duration, 'plant.engine': engine})


def time_plant(config, torques):
    """Seconds per `step` of the plant that `config` builds, over `torques`."""
    from arm_ftc.blocks import make_plant
    plant = make_plant(config)
    start = time.perf_counter()
    for tau in torques:
        plant.step(tau)
    return (time.perf_counter() - start) / len(torques)


def time_core(config):
    """Seconds per step of the ROS-free closed loop."""
    from arm_ftc.blocks import simulate
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    if trajectory.stop_reason:
        raise RuntimeError(trajectory.stop_reason)
    return wall / len(trajectory.t)


def time_graph(path, duration, output):
    """Seconds per step of the one-process graph with the MuJoCo engine, recording a bag."""
    from arm_ftc.runner import run_graph
    result = run_graph(path, {'duration': duration, **MUJOCO}, output=output, overwrite=True)
    if result.fault or result.interrupted:
        raise RuntimeError(f'{path}: {result.fault or result.interrupted}')
    return result.wall_time / result.steps


def _torques(config):
    """Return the proposed controller's torques of a short model-engine run, a real sequence."""
    from arm_ftc.blocks import simulate
    return simulate(config)['tau']


def measure(config_dir=None, duration=2.0, repeats=3, work=None):
    """Time per step of both plants on both arms, of the MuJoCo core and graph; a dict."""
    from arm_ftc.analysis.report import config_directory
    config_dir = Path(config_dir) if config_dir is not None else config_directory()
    work = Path(work or tempfile.mkdtemp(prefix='arm_ftc_bench_mujoco_'))
    configs = {(arm, engine): _config(config_dir, arm, duration, engine)
               for arm in ARMS for engine in ('model', 'mujoco')}
    torques = {arm: _torques(configs[arm, 'model']) for arm in ARMS}
    kinds = [(arm, 'plant', engine) for arm in ARMS for engine in ('model', 'mujoco')]
    kinds += [(GRAPH_ARM, 'core', 'mujoco'), (GRAPH_ARM, 'graph', 'mujoco')]
    runs = {kind: [] for kind in kinds}
    ratios = {f'{arm}_mujoco_plant_to_model_plant': [] for arm in ARMS}
    ratios.update({name: [] for name in TARGETS})
    for repeat in range(repeats):
        order = kinds[repeat % len(kinds):] + kinds[:repeat % len(kinds)]
        per_step = {}
        for kind in order:
            arm, what, engine = kind
            if what == 'plant':
                per_step[kind] = time_plant(configs[arm, engine], torques[arm])
            elif what == 'core':
                per_step[kind] = time_core(configs[arm, engine])
            else:
                per_step[kind] = time_graph(Path(config_dir) / f'{ARMS[arm]}.yaml', duration,
                                            work / f'graph_{repeat}')
            runs[kind].append(per_step[kind])
        for arm in ARMS:
            ratios[f'{arm}_mujoco_plant_to_model_plant'].append(
                per_step[arm, 'plant', 'mujoco'] / per_step[arm, 'plant', 'model'])
        ratios['mujoco_graph_to_mujoco_core'].append(
            per_step[GRAPH_ARM, 'graph', 'mujoco'] / per_step[GRAPH_ARM, 'core', 'mujoco'])
    result = {
        'duration_s': duration, 'repeats': repeats, 'configs': ARMS,
        'time_per_step_us': {'_'.join(kind): 1e6 * statistics.median(values)
                             for kind, values in runs.items()},
        'runs_time_per_step_us': {'_'.join(kind): [1e6 * v for v in values]
                                  for kind, values in runs.items()},
        'ratios': {name: statistics.median(values) for name, values in ratios.items()},
        'runs_ratios': ratios,
    }
    result['targets_met'] = {name: result['ratios'][name] <= limit
                             for name, limit in TARGETS.items()}
    return result


def format_result(result):
    """Format the figures as a plain-text table, the ratios and the target beside them."""
    per_step = result['time_per_step_us']
    lines = [f"{'':<50}{'us/step':>10}{'steps/s':>10}"]
    labels = {'plant_model': 'plant alone, model engine',
              'plant_mujoco': 'plant alone, MuJoCo engine',
              'core_mujoco': 'core loop, MuJoCo engine',
              'graph_mujoco': 'graph with recording, MuJoCo engine'}
    for key, value in per_step.items():
        arm, kind = key.split('_', 1)
        label = f"{'two' if arm == 'two' else 'six'} joints, {labels[kind]}"
        lines.append(f'{label:<50}{value:>10.1f}{1e6 / value:>10.0f}')
    for name, ratio in result['ratios'].items():
        runs = ', '.join(f'{r:.2f}' for r in result['runs_ratios'][name])
        target = ''
        if name in TARGETS:
            met = 'met' if result['targets_met'][name] else 'NOT met'
            target = f'target <= {TARGETS[name]}, {met}; '
        lines.append(f'{name}: {ratio:.2f} ({target}runs {runs})')
    return '\n'.join(lines)


def main(argv=None):
    """Time the arms and print the figures; exit 1 when a target is not met."""
    return run_arm_bench('arm_ftc.benchmark.mujoco', __doc__.splitlines()[1], 2.0,
                         measure, format_result, argv)


if __name__ == '__main__':
    sys.exit(main())

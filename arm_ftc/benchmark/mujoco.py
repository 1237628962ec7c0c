"""
The MuJoCo plant's time per step beside the model plant's, and its graph beside its core loop.

    python -m arm_ftc.benchmark.mujoco [--duration S] [--repeats N] [--json FILE]

Per arm (the two-link of example1_urdf_proposed and the six-joint PUMA of
puma560_six_proposed), each repeat times the plant alone (`step` over the same torque sequence,
the model engine's Plant and MujocoPlant, RK4 at the configuration's substeps), then the
six-joint arm's ROS-free core loop (`blocks.simulate`) and its one-process graph with recording
(`runner.run_graph(..., output=)`), each with plant.engine mujoco and with model: the model
engine's pair, run beside, shows what the graph adds per step (graph - core) whatever the
engine. The order rotates between repeats, ratios are taken within a repeat and the medians
reported. Target: the graph with the MuJoCo engine takes at most 2.5 times its own core loop's
time per step (wall time; the graph's from the plant's step 0 to its last, RunResult.wall_time).

Beside the wall times it reports each run's CPU time per step (the process's, so the graph's
includes its bag writer's sender thread; the writer process runs on another core), which
another program on the machine inflates far less. Runs of WARM_UP s or more come after one
untimed short run of the core loop and of the graph with each engine, so that no repeat pays
the process's first graph (its first context, the first start of the writer process).
"""
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

from arm_ftc.benchmark.output import run_arm_bench

ARMS = {'two': 'example1_urdf_proposed', 'six': 'puma560_six_proposed'}
GRAPH_ARM = 'six'
ENGINES = ('model', 'mujoco')
TARGETS = {'mujoco_graph_to_mujoco_core': 2.5}
WARM_UP = 1.0  # s simulated: runs this long or longer are preceded by an untimed short one
WARM_UP_DURATION = 0.2  # s simulated, the untimed runs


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
    """Seconds per step of the ROS-free closed loop: (wall, CPU)."""
    from arm_ftc.blocks import simulate
    start, cpu = time.perf_counter(), time.process_time()
    trajectory = simulate(config)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    if trajectory.stop_reason:
        raise RuntimeError(trajectory.stop_reason)
    return wall / len(trajectory.t), cpu / len(trajectory.t)


def time_graph(path, duration, output, engine='mujoco'):
    """
    Seconds per step of the one-process graph of plant.engine `engine`, recording a bag.

    Return (wall, CPU): the wall time is the run's own (the plant's step 0 to its last), the
    CPU time the process's from the nodes' start (runner's on_start) to the bag's close.
    """
    from arm_ftc.runner import run_graph
    started = []

    def on_start(_config):
        started.append(time.process_time())
    result = run_graph(path, {'duration': duration, 'plant.engine': engine}, output=output,
                       overwrite=True, on_start=on_start)
    cpu = time.process_time() - started[0]
    if result.fault or result.interrupted:
        raise RuntimeError(f'{path}: {result.fault or result.interrupted}')
    return result.wall_time / result.steps, cpu / result.steps


def _torques(config):
    """Return the proposed controller's torques of a short model-engine run, a real sequence."""
    from arm_ftc.blocks import simulate
    return simulate(config)['tau']


def measure(config_dir=None, duration=5.0, repeats=3, work=None):
    """Time per step of both plants on both arms, of each engine's core and graph; a dict."""
    from arm_ftc.analysis.report import config_directory
    config_dir = Path(config_dir) if config_dir is not None else config_directory()
    work = Path(work or tempfile.mkdtemp(prefix='arm_ftc_bench_mujoco_'))
    configs = {(arm, engine): _config(config_dir, arm, duration, engine)
               for arm in ARMS for engine in ENGINES}
    torques = {arm: _torques(configs[arm, 'model']) for arm in ARMS}
    graph_path = Path(config_dir) / f'{ARMS[GRAPH_ARM]}.yaml'
    kinds = [(arm, 'plant', engine) for arm in ARMS for engine in ENGINES]
    kinds += [(GRAPH_ARM, what, engine) for engine in ENGINES[::-1] for what in ('core', 'graph')]
    runs = {kind: [] for kind in kinds}
    cpu_runs = {kind: [] for kind in kinds if kind[1] != 'plant'}
    ratios = {f'{arm}_mujoco_plant_to_model_plant': [] for arm in ARMS}
    ratios.update({name: [] for name in TARGETS})
    ratios['model_graph_to_model_core'] = []
    cpu_ratios = {f'{engine}_graph_to_{engine}_core': [] for engine in ENGINES[::-1]}
    if duration >= WARM_UP:
        for engine in ENGINES:
            time_core(_config(config_dir, GRAPH_ARM, WARM_UP_DURATION, engine))
            time_graph(graph_path, WARM_UP_DURATION, work / 'warm_up', engine)
    for repeat in range(repeats):
        order = kinds[repeat % len(kinds):] + kinds[:repeat % len(kinds)]
        per_step, cpu_per_step = {}, {}
        for kind in order:
            arm, what, engine = kind
            if what == 'plant':
                per_step[kind] = time_plant(configs[arm, engine], torques[arm])
            elif what == 'core':
                per_step[kind], cpu_per_step[kind] = time_core(configs[arm, engine])
            else:
                per_step[kind], cpu_per_step[kind] = time_graph(
                    graph_path, duration, work / f'graph_{engine}_{repeat}', engine)
            runs[kind].append(per_step[kind])
            if kind in cpu_per_step:
                cpu_runs[kind].append(cpu_per_step[kind])
        for arm in ARMS:
            ratios[f'{arm}_mujoco_plant_to_model_plant'].append(
                per_step[arm, 'plant', 'mujoco'] / per_step[arm, 'plant', 'model'])
        for engine in ENGINES:
            graph, core = (GRAPH_ARM, 'graph', engine), (GRAPH_ARM, 'core', engine)
            ratios[f'{engine}_graph_to_{engine}_core'].append(per_step[graph] / per_step[core])
            cpu_ratios[f'{engine}_graph_to_{engine}_core'].append(
                cpu_per_step[graph] / cpu_per_step[core])
    median_us = {'_'.join(kind): 1e6 * statistics.median(values) for kind, values in runs.items()}
    result = {
        'duration_s': duration, 'repeats': repeats, 'configs': ARMS,
        'load_average': list(os.getloadavg()),
        'time_per_step_us': median_us,
        'runs_time_per_step_us': {'_'.join(kind): [1e6 * v for v in values]
                                  for kind, values in runs.items()},
        'ratios': {name: statistics.median(values) for name, values in ratios.items()},
        'runs_ratios': ratios,
        # what the graph adds to its core loop per step, each engine, from the medians
        'graph_overhead_us': {engine: median_us[f'{GRAPH_ARM}_graph_{engine}']
                              - median_us[f'{GRAPH_ARM}_core_{engine}'] for engine in ENGINES},
        'cpu_time_per_step_us': {'_'.join(kind): 1e6 * statistics.median(values)
                                 for kind, values in cpu_runs.items()},
        'cpu_ratios': {name: statistics.median(values) for name, values in cpu_ratios.items()},
        'runs_cpu_ratios': cpu_ratios,
    }
    result['targets_met'] = {name: result['ratios'][name] <= limit
                             for name, limit in TARGETS.items()}
    return result


def format_result(result):
    """Format the figures as a plain-text table, the ratios and the target beside them."""
    per_step, cpu = result['time_per_step_us'], result.get('cpu_time_per_step_us', {})
    lines = [f"{'':<50}{'us/step':>10}{'steps/s':>10}{'CPU us':>10}"]
    labels = {'plant': 'plant alone', 'core': 'core loop', 'graph': 'graph with recording'}
    for key, value in per_step.items():
        arm, kind, engine = key.split('_')
        name = 'MuJoCo' if engine == 'mujoco' else 'model'
        label = f'{arm} joints, {labels[kind]}, {name} engine'
        cpu_text = f'{cpu[key]:>10.1f}' if key in cpu else ''
        lines.append(f'{label:<50}{value:>10.1f}{1e6 / value:>10.0f}{cpu_text}')
    for name, ratio in result['ratios'].items():
        runs = ', '.join(f'{r:.2f}' for r in result['runs_ratios'][name])
        target = ''
        if name in TARGETS:
            met = 'met' if result['targets_met'][name] else 'NOT met'
            target = f'target <= {TARGETS[name]}, {met}; '
        cpu_text = ''
        if name in result.get('cpu_ratios', {}):
            cpu_runs = ', '.join(f'{r:.2f}' for r in result['runs_cpu_ratios'][name])
            cpu_text = f"; CPU time {result['cpu_ratios'][name]:.2f} (runs {cpu_runs})"
        lines.append(f'{name}: {ratio:.2f} ({target}runs {runs}){cpu_text}')
    overhead = result.get('graph_overhead_us', {})
    if overhead:
        lines.append('graph - core, us/step: ' + ', '.join(
            f"{'MuJoCo' if engine == 'mujoco' else 'model'} engine {value:.1f}"
            for engine, value in overhead.items()))
    if 'load_average' in result:
        lines.append(f"load average {result['load_average'][0]:.1f} at the end")
    return '\n'.join(lines)


def main(argv=None):
    """Time the arms and print the figures; exit 1 when a target is not met."""
    return run_arm_bench('arm_ftc.benchmark.mujoco', __doc__.splitlines()[1], 5.0,
                         measure, format_result, argv)


if __name__ == '__main__':
    sys.exit(main())

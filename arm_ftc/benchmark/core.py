"""
The core loop's time per step per arm, and beside another checkout's core, side by side.

    python -m arm_ftc.benchmark.core [--base CHECKOUT] [--duration S] [--repeats N] [--json FILE]

Arms: Example 1 and Example 2 (closed forms), the six-joint PUMA 560 (URDF), and random serial
chains of 2 and 7 revolute joints (`chain_urdf`, through Pinocchio, with one set of gains), so
that the 7/2 ratio shows how a step's cost grows with the joints on the same kind of model. The
chains are written to a work directory as a URDF and a parameter file each, which any checkout
of the package can load.

Each timing runs `blocks.simulate` in a child process that imports arm_ftc from the given
checkout (this one, or `--base`), after a warm-up run of a few steps in the same process (numba's
kernels load from their cache, Pinocchio's model is built); the child prints seconds per step.
Checkouts alternate run by run and the order of the arms rotates between repeats, so the two
sides of a ratio saw the same machine; the load average is printed beside each repeat.
"""
import argparse
import json
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

from arm_ftc.benchmark.output import log, print_and_save
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]  # the checkout (or install) this module is in
CLOSED_FORMS = ('example1_proposed', 'example2_proposed', 'puma560_six_proposed')
CHAINS = {'chain2': 2, 'chain7': 7}
CHAIN_SEED = 7
TARGETS = {
    'base_ratio': ('<=', 1 / 3, "time per step / the base checkout's (each closed form, PUMA)"),
    'chain7_to_chain2': ('<=', 1.5, "7-joint chain's time per step / the 2-joint chain's"),
}

# The child: put the checkout first on sys.path; for each parameter file, warm up, time one
# run, print s per step (wall and CPU) on a line of its own.
_CHILD = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_config
for path in sys.argv[3:]:
    config = load_config(path, {'duration': float(sys.argv[2])})
    simulate(config, 20)
    start, cpu = time.perf_counter(), time.process_time()
    trajectory = simulate(config)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    if trajectory.stop_reason:
        raise SystemExit(f'{path}: {trajectory.stop_reason}')
    print(wall / len(trajectory.t), cpu / len(trajectory.t), flush=True)
"""


def chain_urdf(joints, seed=CHAIN_SEED):
    """
    Return the URDF text of a random serial chain of `joints` revolute joints.

    The axes alternate between z and y (a yaw-pitch arm), so gravity along -z loads the pitch
    joints; links are 0.2-0.4 m long with masses of 0.5-3 kg falling along the chain and the
    centre of mass off the link's axis by up to 2 cm, so that the inertia matrix is full.
    """
    rng = np.random.default_rng(seed)
    parts = [f'<robot name="chain{joints}">', '  <link name="base_link"/>']
    parent, offset = 'base_link', 0.1
    for j in range(1, joints + 1):
        length = rng.uniform(0.2, 0.4)
        mass = rng.uniform(0.5, 3.0) * (1.0 - 0.5 * (j - 1) / max(joints - 1, 1))
        com = (length / 2, *rng.uniform(-0.02, 0.02, 2))
        rod = mass * length ** 2 / 12
        axis = '0 0 1' if j % 2 == 1 else '0 1 0'
        parts += [
            f'  <joint name="joint{j}" type="revolute">',
            f'    <parent link="{parent}"/><child link="link{j}"/>',
            f'    <origin xyz="{offset:.6f} 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>',
            '    <limit lower="-6.28" upper="6.28" effort="1000" velocity="100"/>',
            '  </joint>',
            f'  <link name="link{j}"><inertial>',
            f'    <origin xyz="{com[0]:.6f} {com[1]:.6f} {com[2]:.6f}" rpy="0 0 0"/>',
            f'    <mass value="{mass:.6f}"/>',
            f'    <inertia ixx="{0.1 * rod + 1e-3:.6f}" ixy="0" ixz="0" iyy="{rod + 1e-3:.6f}" '
            f'iyz="0" izz="{rod + 1e-3:.6f}"/>',
            '  </inertial></link>',
        ]
        parent, offset = f'link{j}', length
    parts.append('</robot>')
    return '\n'.join(parts) + '\n'


def chain_config(joints, directory, seed=CHAIN_SEED):
    """
    Write `chain<joints>.urdf` and `chain<joints>.yaml` into `directory`; return the YAML's path.

    The gains are those of the six-joint PUMA's proposed controller; the reference is a sinusoid
    of 0.3 rad per joint at 1 rad/s, alternating sin and cos, and the arm starts on it. Each
    joint has a reflected motor inertia of 0.2 kg m^2 (urdf.armature), as a geared arm has.
    """
    from arm_ftc.core.models.urdf import UrdfArm
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    urdf_path = directory / f'chain{joints}.urdf'
    urdf_path.write_text(chain_urdf(joints, seed))
    armature = [0.2] * joints
    model = UrdfArm(urdf_path, gravity=(0.0, 0.0, -9.81), armature=armature)
    phase = [0.0 if j % 2 == 0 else math.pi / 2 for j in range(joints)]
    amplitude = [0.3] * joints
    start = [a * math.sin(p) for a, p in zip(amplitude, phase)]
    ones = [1.0] * joints
    parameters = {
        'model': 'urdf',
        'urdf': {'file': str(urdf_path), 'joints': [], 'gravity': [0.0, 0.0, -9.81],
                 'armature': armature, 'parameters': 'base'},
        'control_period': 0.001, 'duration': 20.0,
        'plant': {'substeps': 1, 'initial_position': start, 'initial_velocity': [0.0] * joints,
                  'backlash': {'slope': ones, 'right': [0.1] * joints, 'left': [-0.1] * joints,
                               'initial_output': [0.0] * joints}},
        'reference': {'type': 'sinusoid', 'amplitude': amplitude, 'frequency': ones,
                      'phase': phase, 'offset': [0.0] * joints},
        'command_filter': {'r1': [80.0] * joints, 'r2': [80.0] * joints,
                           'discretisation': 'explicit', 'x2c_dot_sample': 'new_input',
                           'substeps': 10},
        'controller': {'k1': 50.0, 'k2': 50.0, 'phi1': 20.0, 'phi2': 20.0, 'kappa1': 20.0,
                       'gamma_numerator': 3, 'gamma_denominator': 5,
                       'adaptation_gain': [0.1] * model.p, 'rho': 1.0, 'leakage': 'gamma',
                       'initial_estimate': 0.5, 'substeps': 10},
    }
    path = directory / f'chain{joints}.yaml'
    # through JSON: each list its own object, so that YAML writes no aliases (ROS reads none)
    document = json.loads(json.dumps({'/**': {'ros__parameters': parameters}}))
    path.write_text(yaml.safe_dump(document, default_flow_style=None))
    return path


def arm_configs(directory, config_dir=None):
    """Return {arm name: parameter file}: the closed forms and PUMA, then the chains."""
    config_dir = Path(config_dir) if config_dir else ROOT / 'config'
    if not (config_dir / f'{CLOSED_FORMS[0]}.yaml').exists():
        from arm_ftc.analysis.report import config_directory  # installed: the share directory
        config_dir = config_directory()
    arms = {name: config_dir / f'{name}.yaml' for name in CLOSED_FORMS}
    arms.update({name: chain_config(n, directory) for name, n in CHAINS.items()})
    return arms


def time_in_child(checkout, config_paths, duration):
    """
    Run the core of `checkout` on each of `config_paths` in turn, in one child.

    Return [{'wall', 'cpu'}: s per step], one per parameter file.
    """
    env = dict(os.environ, PYTHONPATH=str(checkout))
    done = subprocess.run([sys.executable, '-c', _CHILD, str(checkout), repr(float(duration)),
                           *map(str, config_paths)], capture_output=True, text=True, env=env,
                          timeout=600)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        raise RuntimeError(f'{checkout}: {lines[-1] if lines else f"exit {done.returncode}"}')
    rows = [line.split() for line in done.stdout.strip().splitlines()[-len(config_paths):]]
    return [{'wall': float(wall), 'cpu': float(cpu)} for wall, cpu in rows]


def measure(base=None, duration=2.0, repeats=3, work=None, config_dir=None, log=None,
            one_child=False):
    """
    Time each arm's core, this checkout's and (with `base`) the base's, alternating.

    Return a JSON-ready dict: per arm and checkout the median us per step, in wall time and in
    the child's CPU time (which a loaded machine shifts less: the loop waits for nothing), the
    medians of the per-repeat ratios to the base, the 7/2 chain ratios, and the load average
    of each repeat. With `one_child` (a smoke test) each checkout times every arm of a repeat
    in one child, one after the other, rather than each arm in a child of its own.
    """
    log = log or (lambda text: None)
    work = Path(work or tempfile.mkdtemp(prefix='arm_ftc_bench_core_'))
    arms = arm_configs(work / 'arms', config_dir)
    sides = {'head': ROOT} | ({'base': Path(base).resolve()} if base else {})
    # Each checkout runs the shipped arms from its own config/ (a file may set parameters an
    # older checkout does not know); the chains are written once, for both.
    paths = {side: dict(arms) for side in sides}
    if base and config_dir is None and (sides['base'] / 'config').is_dir():
        paths['base'].update({name: sides['base'] / 'config' / f'{name}.yaml'
                              for name in CLOSED_FORMS})
    runs = {side: {arm: [] for arm in arms} for side in sides}
    loads = []
    names = list(arms)
    for repeat in range(repeats):
        order = names[repeat % len(names):] + names[:repeat % len(names)]
        loads.append(os.getloadavg()[0])
        for i, group in enumerate([order] if one_child else [[arm] for arm in order]):
            # alternate which checkout goes first, arm by arm and repeat by repeat
            first = list(sides) if (i + repeat) % 2 == 0 else list(sides)[::-1]
            for side in first:
                timed = time_in_child(sides[side], [paths[side][arm] for arm in group],
                                      duration)
                for arm, figures in zip(group, timed):
                    runs[side][arm].append(figures)
        log(f'[bench core] repeat {repeat + 1}/{repeats}, load {loads[-1]:.2f}: '
            + ', '.join(f'{arm} {1e6 * runs["head"][arm][-1]["cpu"]:.1f} us' for arm in names))
    result = {'duration_s': duration, 'repeats': repeats, 'checkouts': {
        side: str(path) for side, path in sides.items()}, 'load_average': loads,
        'load_average_end': os.getloadavg()[0], 'cpus': os.cpu_count(), 'arms': {}}

    def median_ratio(top, bottom, clock):
        return statistics.median(a[clock] / b[clock] for a, b in zip(top, bottom))
    for arm in names:
        row = {}
        for side in sides:
            for clock in ('cpu', 'wall'):
                row[f'{side}_{clock}_us'] = 1e6 * statistics.median(
                    r[clock] for r in runs[side][arm])
            row[f'runs_{side}'] = runs[side][arm]
        if base:
            for clock in ('cpu', 'wall'):
                row[f'{clock}_ratio_to_base'] = median_ratio(runs['head'][arm],
                                                             runs['base'][arm], clock)
        result['arms'][arm] = row
    for side in sides:
        for clock in ('cpu', 'wall'):
            result[f'{side}_{clock}_chain7_to_chain2'] = median_ratio(
                runs[side]['chain7'], runs[side]['chain2'], clock)
            result[f'{side}_{clock}_chain7_to_example1'] = median_ratio(
                runs[side]['chain7'], runs[side][CLOSED_FORMS[0]], clock)
    return result


def format_result(result):
    """Return the figures as a plain-text table: CPU time per step, wall time beside it."""
    sides = list(result['checkouts'])
    header = f"{'us per step (CPU / wall)':<24}" + ''.join(f'{side:>18}' for side in sides)
    if 'base' in sides:
        header += f"{'new/base CPU':>14}{'new/base wall':>15}"
    lines = [header]
    for arm, row in result['arms'].items():
        line = f'{arm:<24}' + ''.join(
            f"{row[f'{side}_cpu_us']:>9.1f} /{row[f'{side}_wall_us']:>7.1f}" for side in sides)
        if 'base' in sides:
            line += f"{row['cpu_ratio_to_base']:>14.3f}{row['wall_ratio_to_base']:>15.3f}"
        lines.append(line)
    for side in sides:
        lines.append(f'{side}: 7-joint chain / 2-joint chain '
                     f"{result[f'{side}_cpu_chain7_to_chain2']:.2f} CPU, "
                     f"{result[f'{side}_wall_chain7_to_chain2']:.2f} wall (target <= 1.5); "
                     f"7-joint chain / Example 1 {result[f'{side}_cpu_chain7_to_example1']:.2f} "
                     'CPU')
    if 'base' in sides:
        lines.append('target: new/base <= 0.333 for example1, example2 and the six-joint PUMA')
    loads = ', '.join(f'{x:.2f}' for x in result['load_average'])
    lines.append(f"{result['repeats']} repeats of {result['duration_s']:g} s, medians; "
                 f'load average (1 min) at each repeat: {loads}, at the end '
                 f"{result['load_average_end']:.2f}, on {result['cpus']} CPUs")
    for side, path in result['checkouts'].items():
        lines.append(f'{side}: {path}')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m arm_ftc.benchmark.core',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--base', help='a checkout of arm_ftc to time side by side')
    parser.add_argument('--duration', type=float, default=2.0, help='simulated s per run')
    parser.add_argument('--repeats', type=int, default=3, help='repeats; medians are reported')
    parser.add_argument('--json', help='write the figures to this file')
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.duration <= 0:
        print('arm_ftc.benchmark.core: --repeats must be >= 1 and --duration > 0',
              file=sys.stderr)
        return 2
    if args.base and not (Path(args.base) / 'arm_ftc' / 'blocks.py').exists():
        print(f'arm_ftc.benchmark.core: --base {args.base}: not a checkout of arm_ftc '
              '(no arm_ftc/blocks.py in it)', file=sys.stderr)
        return 2
    result = measure(args.base, args.duration, args.repeats, log=log)
    print_and_save(result, format_result(result), args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())

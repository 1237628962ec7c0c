"""
A Monte Carlo study with the batch engine beside the local pool of graphs, in one sitting.

    python -m arm_ftc.benchmark.study [--runs 256] [--duration 20] [--pool-runs 4]
                                      [--workers 2] [--batch-size 128] [--check 2]
                                      [--base CHECKOUT] [--json FILE]
    python -m arm_ftc.benchmark.study --scale [1000 10000] [--duration 0.2] [--check 0]
                                      [--base CHECKOUT]

The study is config/studies/monte_carlo_example1.yaml (random backlash width and model error,
two controllers) with as many draws as make `--runs` runs, each `--duration` simulated seconds.
The pool of graphs (`--engine local`, `--workers` processes) makes only the first `--pool-runs`
of them -- a graph of Example 1 takes tens of seconds -- and its time is scaled to all the runs;
the batch engine makes all of them, its sample of graphs (`--check`) included. With `--base`,
the pool is that checkout's (`arm-ftc study` of, say, main), else this one's. The load average
is printed beside each figure: the two share the machine with whatever else runs on it.

`--scale N ...` measures studies of thousands of runs instead, each command a child of its own:
the expansion (`arm-ftc study --dry-run`'s CPU time less a two-run study's, per run) and, over
the whole batch study with its report (`--check` graphs, none by default here), the peak
resident memory of the study's own process (getrusage(RUSAGE_SELF) at its exit) and of all of
it (os.wait4's: the study's, or its largest worker's if that is larger). The growth of the
study's own peak from the smallest size to the largest, per run, is what each run costs the
study to hold. With `--base`, that checkout's study is measured too, beside this one's, size by
size. Short runs (`--duration`, 0.2 s by default) keep the machine time small: a batch keeps no
trajectory, so a run's memory does not depend on its duration.

The study is the shipped one, found as the runs' files are (`parameters.share_directories`):
in this checkout, else in the installed package's share directory.
"""
import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from arm_ftc.benchmark.output import log, print_and_save
from arm_ftc.parameters import share_directories
import yaml

ROOT = Path(__file__).resolve().parents[2]  # the directory that holds the arm_ftc package
STUDY = Path('config') / 'studies' / 'monte_carlo_example1.yaml'
TARGET = 20.0  # batch engine at least this many times faster than the pool, over all the runs


def shipped_study():
    """Return the path of the shipped Monte Carlo study: the checkout's, else the installed."""
    for folder in share_directories():
        if (folder / STUDY).is_file():
            return folder / STUDY
    raise SystemExit(f'arm_ftc.benchmark.study: no {STUDY} in this checkout nor in the '
                     'installed package (its share/arm_ftc)')


def write_study(folder, runs, duration):
    """Write the Monte Carlo study with runs / 2 draws (two controllers); return its path."""
    study = shipped_study()
    document = yaml.safe_load(study.read_text())
    controllers = len(document['controllers'])
    document['random']['samples'] = max(1, runs // controllers)
    document['base'] = str((study.parent / document['base']).resolve())
    document['set']['duration'] = duration
    path = Path(folder) / f'monte_carlo_{runs}.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def run_cli(checkout, arguments, cwd):
    """Run `arm-ftc study ARGUMENTS` of `checkout` in a child; return (wall s, loads)."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    before = os.getloadavg()[0]
    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'arm_ftc.cli', 'study', *arguments, '--quiet'],
                          cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode:
        raise SystemExit(f'arm-ftc study {" ".join(arguments)} failed ({done.returncode}): '
                         + (done.stderr.strip().splitlines() or [''])[-1])
    return wall, (round(before, 2), round(os.getloadavg()[0], 2))


def measure(runs, duration, pool_runs, workers, batch_size, check, base=None, log=print):
    """Time the pool on `pool_runs` runs and the batch engine on `runs`; return the figures."""
    with tempfile.TemporaryDirectory(prefix='arm_ftc_bench_study_') as work:
        work = Path(work)
        full = write_study(work, runs, duration)
        subset = write_study(work, pool_runs, duration)
        pool_checkout = Path(base).resolve() if base else ROOT
        log(f'pool of graphs ({pool_checkout}): {pool_runs} runs of {duration:g} s, '
            f'{workers} workers ...')
        pool_wall, pool_load = run_cli(pool_checkout, [str(subset), '--engine', 'local',
                                                       '--workers', str(workers),
                                                       '--out', str(work / 'pool')], work)
        log(f'  {pool_wall:.1f} s (load {pool_load[0]} -> {pool_load[1]})')
        log(f'batch engine: {runs} runs of {duration:g} s, {workers} workers, batches of '
            f'{batch_size}, {check} checked as graphs ...')
        batch_wall, batch_load = run_cli(ROOT, [str(full), '--engine', 'batch', '--workers',
                                                str(workers), '--batch-size', str(batch_size),
                                                '--check', str(check),
                                                '--out', str(work / 'batch')], work)
        log(f'  {batch_wall:.1f} s (load {batch_load[0]} -> {batch_load[1]})')
        rows = list((work / 'batch' / 'runs').glob('*.json'))
        loop = max(json.loads(p.read_text())['timing'].get('wall_time_s', 0) for p in rows)
        checks = (work / 'batch' / 'check.csv').read_text().strip().splitlines()[1:]
    pool_scaled = pool_wall * runs / pool_runs
    return {
        'runs': runs, 'duration_s': duration, 'workers': workers, 'batch_size': batch_size,
        'pool_checkout': str(pool_checkout), 'pool_runs': pool_runs,
        'pool_wall_s': round(pool_wall, 2), 'pool_load': pool_load,
        'pool_scaled_s': round(pool_scaled, 1), 'batch_wall_s': round(batch_wall, 2),
        'batch_longest_loop_s': loop, 'batch_load': batch_load, 'check': checks,
        'speed_up': round(pool_scaled / batch_wall, 1), 'cpus': os.cpu_count(),
    }


def format_result(r):
    """Return the figures as a few lines of text, with the target."""
    met = 'met' if r['speed_up'] >= TARGET else 'NOT met'
    return '\n'.join([
        f"Monte Carlo of Example 1: {r['runs']} runs of {r['duration_s']:g} s, "
        f"{r['workers']} workers, {r['cpus']} CPUs",
        f"  pool of graphs: {r['pool_runs']} runs in {r['pool_wall_s']:.1f} s "
        f"(load {r['pool_load'][0]} -> {r['pool_load'][1]}), scaled to {r['runs']}: "
        f"{r['pool_scaled_s']:.0f} s",
        f"  batch engine:   {r['runs']} runs in {r['batch_wall_s']:.1f} s "
        f"(load {r['batch_load'][0]} -> {r['batch_load'][1]}; longest batch loop "
        f"{r['batch_longest_loop_s']:.1f} s; batches of {r['batch_size']})",
        f"  speed-up: {r['speed_up']:.1f}x (target >= {TARGET:g}x: {met})",
        '  check (run, controller, ok, ..., worst relative difference):',
        *(f'    {line}' for line in r['check']),
    ])


# Runs `arm-ftc` and writes, as it exits, its own peak resident memory (kB) to argv[1].
PEAK = """
import resource, sys
output, sys.argv = sys.argv[1], ['arm-ftc'] + sys.argv[2:]
from arm_ftc.cli import main
try:
    status = main()
finally:
    with open(output, 'w') as stream:
        stream.write(str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
sys.exit(status)
"""


def run_child(arguments, cwd, checkout=ROOT):
    """
    Run `arm-ftc ARGUMENTS` of `checkout`; return (CPU s, peak RSS MB, own peak MB, wall, load).

    The peak RSS is os.wait4's (the largest of the process and its workers), the own peak the
    study process's alone.
    """
    env = dict(os.environ, PYTHONPATH=str(checkout))
    started = time.perf_counter()
    with tempfile.TemporaryFile() as err, tempfile.NamedTemporaryFile('r') as peak:
        child = subprocess.Popen([sys.executable, '-c', PEAK, peak.name, *arguments], cwd=cwd,
                                 env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(child.pid, 0)
        child.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - started
        if child.returncode:
            err.seek(0)
            last = (err.read().decode(errors='replace').strip().splitlines() or [''])[-1]
            raise SystemExit(f'arm-ftc {" ".join(arguments)} failed ({child.returncode}): '
                             + last)
        own = int(peak.read() or 0) / 1024
    return (usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, own, wall,
            round(os.getloadavg()[0], 2))


def measure_scale(runs, duration, workers, batch_size, check, checkout=ROOT, log=print):
    """Expand, then run, a batch study of `runs` runs of `checkout`; return its figures."""
    with tempfile.TemporaryDirectory(prefix='arm_ftc_bench_scale_') as work:
        small, path = write_study(work, 2, duration), write_study(work, runs, duration)
        # expansion: a dry run's CPU time, less a two-run study's (the start of the process)
        base = run_child(['study', str(small), '--dry-run'], work, checkout)
        dry = run_child(['study', str(path), '--dry-run'], work, checkout)
        expand_ms = 1000 * (dry[0] - base[0]) / (runs - 2)
        log(f'  expansion: {expand_ms:.2f} ms CPU per run (load {dry[4]})')
        cpu, rss, own, wall, load = run_child(
            ['study', str(path), '--engine', 'batch', '--workers', str(workers), '--batch-size',
             str(batch_size), '--check', str(check), '--quiet', '--out', str(Path(work) / 'out')],
            work, checkout)
        rows = len((Path(work) / 'out' / 'results.csv').read_text().splitlines()) - 1
    return {'runs': rows, 'duration_s': duration, 'expand_ms_per_run': round(expand_ms, 2),
            'expand_load': dry[4], 'rss_peak_mb': round(rss, 1), 'own_peak_mb': round(own, 1),
            'wall_s': round(wall, 1), 'load': load}


def growth(rows, field):
    """Return the growth of `field` (MB) per run, in bytes, from the first size to the last."""
    extra = rows[-1]['runs'] - rows[0]['runs']
    return round(2 ** 20 * (rows[-1][field] - rows[0][field]) / extra) if extra else None


def scale(sizes, duration, workers, batch_size, check, base=None, log=print):
    """Measure `measure_scale` for each size (and `base`'s, beside); return the figures."""
    sides = {'head': ROOT} | ({'base': Path(base).resolve()} if base else {})
    rows = {side: [] for side in sides}
    for runs in sizes:
        for side, checkout in sides.items():
            log(f'{side} ({checkout}): batch study of {runs} runs of {duration:g} s ...')
            rows[side].append(measure_scale(runs, duration, workers, batch_size, check,
                                            checkout, log))
            log(f'  {rows[side][-1]}')
    return {'sides': {side: {'checkout': str(sides[side]), 'sizes': rows[side],
                             'own_bytes_per_run': growth(rows[side], 'own_peak_mb'),
                             'rss_bytes_per_run': growth(rows[side], 'rss_peak_mb')}
                      for side in sides},
            'workers': workers, 'batch_size': batch_size, 'check': check,
            'cpus': os.cpu_count()}


def format_scale(r):
    """Return the figures of `scale` as a few lines of text."""
    lines = [f"Batch studies of Example 1's Monte Carlo at scale ({r['workers']} workers, "
             f"batches of {r['batch_size']}, {r['check']} checked as graphs, {r['cpus']} CPUs)"]
    for side, figures in r['sides'].items():
        lines += [f"{side}: {figures['checkout']}",
                  '    runs  expand ms/run (load)  study peak MB  peak RSS MB  wall s  load']
        for s in figures['sizes']:
            lines.append(f"  {s['runs']:6d}  {s['expand_ms_per_run']:13.2f} "
                         f"({s['expand_load']:4.1f})  {s['own_peak_mb']:13.1f}  "
                         f"{s['rss_peak_mb']:11.1f}  {s['wall_s']:6.1f}  {s['load']:.2f}")
        lines.append(f"  growth per run: study {figures['own_bytes_per_run']} B, peak RSS "
                     f"{figures['rss_bytes_per_run']} B")
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m arm_ftc.benchmark.study',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--runs', type=int, default=256)
    parser.add_argument('--duration', type=float, default=20.0, help='simulated s per run')
    parser.add_argument('--pool-runs', type=int, default=4, help='runs the pool makes')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--batch-size', type=int, default=128)
    parser.add_argument('--check', type=int, default=2)
    parser.add_argument('--base', help='a checkout whose pool of graphs (with --scale: whose '
                        'batch studies) is timed beside this one')
    parser.add_argument('--json', help='write the figures to this file')
    parser.add_argument('--scale', type=int, nargs='*',
                        help='measure batch studies of these sizes instead (default 1000 10000)')
    args = parser.parse_args(argv)
    if args.scale is not None:
        sizes = sorted(args.scale or [1000, 10000])
        duration = args.duration if '--duration' in (argv or sys.argv) else 0.2
        check = args.check if '--check' in (argv or sys.argv) else 0
        if min(sizes) < 4 or duration <= 0:
            print('arm_ftc.benchmark.study: --scale sizes must be >= 4, --duration > 0',
                  file=sys.stderr)
            return 2
        result = scale(sizes, duration, args.workers, args.batch_size, check, args.base,
                       log=log)
        print_and_save(result, format_scale(result), args.json)
        return 0
    if min(args.runs, args.pool_runs, args.workers, args.batch_size) < 1 or args.duration <= 0:
        print('arm_ftc.benchmark.study: --runs, --pool-runs, --workers and --batch-size must be '
              '>= 1, --duration > 0', file=sys.stderr)
        return 2
    result = measure(args.runs, args.duration, args.pool_runs, args.workers, args.batch_size,
                     args.check, args.base,
                     log=log)
    print_and_save(result, format_result(result), args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
A Monte Carlo study with the batch engine beside the local pool of graphs, in one sitting.

    python -m arm_ftc.benchmark.study [--runs 256] [--duration 20] [--pool-runs 4]
                                      [--workers 2] [--batch-size 128] [--check 2]
                                      [--base CHECKOUT] [--json FILE]
    python -m arm_ftc.benchmark.study --scale [1000 10000] [--duration 0.2] [--trace]

The study is config/studies/monte_carlo_example1.yaml (random backlash width and model error,
two controllers) with as many draws as make `--runs` runs, each `--duration` simulated seconds.
The pool of graphs (`--engine local`, `--workers` processes) makes only the first `--pool-runs`
of them -- a graph of Example 1 takes tens of seconds -- and its time is scaled to all the runs;
the batch engine makes all of them, its sample of graphs (`--check`) included. With `--base`,
the pool is that checkout's (`arm-ftc study` of, say, main), else this one's. The load average
is printed beside each figure: the two share the machine with whatever else runs on it.

`--scale N ...` measures a study of thousands of runs instead, each size in a fresh process:
the expansion of the study (ms of CPU per run, `study.expand`) and, over the whole batch study
with its report (`--check` graphs, none by default here), the study process's peak resident
memory and, with `--trace`, tracemalloc's peak (slower: every allocation is traced); the
growth from the smallest size to the largest, per run, is what each run costs the study to
hold (its row and its share of the figures' summaries). Short runs (`--duration`, 0.2 s by
default) keep the machine time small: a run's memory does not depend on its duration.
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
import yaml

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / 'config' / 'studies' / 'monte_carlo_example1.yaml'
TARGET = 20.0  # batch engine at least this many times faster than the pool, over all the runs


def write_study(folder, runs, duration):
    """Write the Monte Carlo study with runs / 2 draws (two controllers); return its path."""
    document = yaml.safe_load(STUDY.read_text())
    controllers = len(document['controllers'])
    document['random']['samples'] = max(1, runs // controllers)
    document['base'] = str((STUDY.parent / document['base']).resolve())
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


def measure_scale(runs, duration, workers, batch_size, check, trace):
    """Expand and run a batch study of `runs` runs in this process; return its figures."""
    import gc
    import resource
    import tracemalloc
    from arm_ftc.study import expand, load_study, run_study
    with tempfile.TemporaryDirectory(prefix='arm_ftc_bench_scale_') as work:
        path = write_study(work, runs, duration)
        study = load_study(path)
        started, load = time.process_time(), os.getloadavg()[0]
        specs = expand(study)
        expand_ms = 1000 * (time.process_time() - started) / len(specs)
        del specs
        gc.collect()
        if trace:
            tracemalloc.start()
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        started_wall = time.perf_counter()
        outcome = run_study(study, Path(work) / 'out', engine='batch', workers=workers,
                            batch_size=batch_size, check=check, progress=None)
        wall = time.perf_counter() - started_wall
        traced = tracemalloc.get_traced_memory()[1] / 2 ** 20 if trace else None
        held = tracemalloc.get_traced_memory()[0] / 2 ** 20 if trace else None
        if trace:
            tracemalloc.stop()
        return {'runs': len(outcome.rows), 'duration_s': duration, 'expand_ms_per_run':
                round(expand_ms, 2), 'expand_load': round(load, 2),
                'rss_before_mb': round(before, 1),
                'rss_peak_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                                     1),
                'worker_rss_peak_mb': round(
                    resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1),
                'traced_peak_mb': traced and round(traced, 1),
                'traced_end_mb': held and round(held, 1), 'wall_s': round(wall, 1),
                'load': round(os.getloadavg()[0], 2), 'ok': outcome.counts.get('ok', 0)}


def scale(sizes, duration, workers, batch_size, check, trace, log=print):
    """Measure `measure_scale` for each size, each in a fresh process; return the figures."""
    rows = []
    for runs in sizes:
        log(f'batch study of {runs} runs of {duration:g} s ...')
        command = [sys.executable, '-m', 'arm_ftc.benchmark.study', '--scale-child', str(runs),
                   '--duration', str(duration), '--workers', str(workers), '--batch-size',
                   str(batch_size), '--check', str(check)] + (['--trace'] if trace else [])
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        done = subprocess.run(command, capture_output=True, text=True, env=env)
        if done.returncode:
            raise SystemExit(f'{" ".join(command)} failed ({done.returncode}): '
                             + (done.stderr.strip().splitlines() or [''])[-1])
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        log(f'  {rows[-1]}')
    first, last = rows[0], rows[-1]
    extra = last['runs'] - first['runs']
    growth = {name: round(1024 * (last[name] - first[name]) / extra, 1) if extra and
              last[name] is not None else None for name in ('rss_peak_mb', 'traced_peak_mb')}
    return {'sizes': rows, 'workers': workers, 'batch_size': batch_size, 'check': check,
            'kb_per_run': growth, 'cpus': os.cpu_count()}


def format_scale(r):
    """Return the figures of `scale` as a few lines of text."""
    lines = [f"Batch studies of Example 1's Monte Carlo at scale ({r['workers']} workers, "
             f"batches of {r['batch_size']}, {r['check']} checked as graphs, {r['cpus']} CPUs)",
             '  runs    expand ms/run  peak RSS MB  traced peak MB  worker RSS MB  wall s  load']
    for s in r['sizes']:
        traced = f"{s['traced_peak_mb']:14.1f}" if s['traced_peak_mb'] is not None else \
            f"{'-':>14}"
        lines.append(f"  {s['runs']:6d}  {s['expand_ms_per_run']:13.2f}  {s['rss_peak_mb']:11.1f}"
                     f"  {traced}  {s['worker_rss_peak_mb']:13.1f}  {s['wall_s']:6.1f}  "
                     f"{s['load']:.2f}")
    growth = r['kb_per_run']
    lines.append(f"  growth per run: peak RSS {growth['rss_peak_mb']} kB"
                 + (f", traced peak {growth['traced_peak_mb']} kB"
                    if growth['traced_peak_mb'] is not None else ''))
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
    parser.add_argument('--base', help='a checkout whose pool of graphs is timed')
    parser.add_argument('--json', help='write the figures to this file')
    parser.add_argument('--scale', type=int, nargs='*',
                        help='measure batch studies of these sizes instead (default 1000 10000)')
    parser.add_argument('--trace', action='store_true', help='with --scale: tracemalloc too')
    parser.add_argument('--scale-child', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.scale_child:
        print(json.dumps(measure_scale(args.scale_child, args.duration, args.workers,
                                       args.batch_size, args.check, args.trace)))
        return 0
    if args.scale is not None:
        sizes = sorted(args.scale or [1000, 10000])
        duration = args.duration if '--duration' in (argv or sys.argv) else 0.2
        check = args.check if '--check' in (argv or sys.argv) else 0
        if min(sizes) < 2 or duration <= 0:
            print('arm_ftc.benchmark.study: --scale sizes must be >= 2, --duration > 0',
                  file=sys.stderr)
            return 2
        result = scale(sizes, duration, args.workers, args.batch_size, check, args.trace,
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

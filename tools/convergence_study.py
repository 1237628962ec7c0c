#!/usr/bin/env python3
r"""
Step-size convergence of the paper's closed loops: steady RMS of OTE as the control period shrinks.

Halves (or sets) the control period h with every substep count fixed, so every internal step
(plant RK4, command filter, compensation xi1) shrinks with it, and prints per configuration and
h: the steady RMS of the overall tracking error OTE = ||q - xd|| (from --steady-from to the end),
its maximum there, the settling time (from which on OTE stays below the example's tolerance) and
the change of the steady RMS from the previous row.

With --perturb, every (configuration, h) is also run with q(0) moved by (+eps, -eps, ...) for each
eps given, and the RMS column shows the range over all those runs: the proposed controller's
error comes in irregular bursts, so a 1e-12 change of q(0) moves its RMS at the per-cent level,
and a difference smaller than that range says nothing. The baselines do not move.

    python tools/convergence_study.py [--configs NAME ...] [--periods MS ...] [--duration S]
                                      [--steady-from S] [--perturb EPS ...] [--workers N]

The step-size table of docs/fidelity.md comes from

    python tools/convergence_study.py --configs example2_proposed example2_baseline_case3 \
        --periods 1 0.5 0.25 0.125 0.1 0.05 0.025 0.0125 --perturb 1e-12 1e-10 --workers 2

The cost of a run grows as 1/h, so the smallest periods dominate; --workers runs them side by side.
"""
import argparse
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arm_ftc.blocks import simulate  # noqa: E402
from arm_ftc.parameters import load_parameter_file, resolve  # noqa: E402
import numpy as np  # noqa: E402

DEFAULT_CONFIGS = ('example1_proposed', 'example2_proposed')
# settling tolerance on OTE in rad, per example (the tracking claims)
TOLERANCES = {'example1': 0.1, 'example2': 0.02}


def settling_time(t, ote, tolerance):
    """First time from which OTE stays below tolerance; nan if it never settles."""
    above = np.nonzero(ote >= tolerance)[0]
    if len(above) == 0:
        return t[0]
    if above[-1] == len(t) - 1:
        return float('nan')
    return t[above[-1] + 1]


def tolerance_of(name):
    return next((v for k, v in TOLERANCES.items() if name.startswith(k)), 0.1)


def run_one(name, period, duration, steady_from, perturbation=0.0):
    """One closed-loop run: a dict of its metrics, or of its stop reason."""
    given = load_parameter_file(ROOT / 'config' / f'{name}.yaml')
    given['control_period'] = period
    given['duration'] = duration
    if perturbation:
        q0 = np.asarray(resolve(dict(given))['plant.initial_position'], dtype=float)
        signs = np.where(np.arange(q0.size) % 2 == 0, 1.0, -1.0)
        given['plant.initial_position'] = (q0 + perturbation * signs).tolist()
    config = resolve(given)
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    t, ote = trajectory.t, trajectory.ote
    window = t >= steady_from
    result = {'name': name, 'period': period, 'perturbation': perturbation, 'steps': len(t),
              'wall': wall,
              'stopped': trajectory.stop_reason or ('' if window.any() else 'no steady window')}
    if not result['stopped']:
        result.update(rms=float(np.sqrt(np.mean(ote[window] ** 2))), peak=float(ote[window].max()),
                      settling=settling_time(t, ote, tolerance_of(name)))
    return result


def study(configs, periods, duration, steady_from, perturbations=(), workers=1, out=print):
    """
    Run every (configuration, period, perturbation) and print one table per configuration.

    Return {(name, period): [results]}, the unperturbed run first.
    """
    jobs = [(name, h, duration, steady_from, eps) for name in configs for h in periods
            for eps in (0.0, *perturbations)]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context('spawn')) as pool:
            results = list(pool.map(run_one, *zip(*jobs)))
    else:
        results = [run_one(*job) for job in jobs]
    table = {}
    for result in results:
        table.setdefault((result['name'], result['period']), []).append(result)
    for name in configs:
        out(f'\n{name}  (duration {duration:g} s, steady window {steady_from:g} s to end, '
            f'settling tolerance {tolerance_of(name):g} rad'
            + (f', RMS range over q(0) moved by 0, '
               f"{', '.join(f'{e:g}' for e in perturbations)} rad)"
               if perturbations else ')'))
        rms_heading = 'steady RMS (range)' if perturbations else 'steady RMS'
        header = (f"{'h [ms]':>8} {'steps':>8} {rms_heading:>25} {'max OTE':>12} "
                  f"{'settling [s]':>13} {'dRMS':>11} {'wall [s]':>9}")
        out(header)
        out('-' * len(header))
        previous = None
        for h in periods:
            runs = table[(name, h)]
            first = runs[0]
            if first['stopped']:
                out(f"{h * 1e3:8.4g} {first['steps']:8d}  stopped: {first['stopped']}")
                previous = None
                continue
            rms = first['rms']
            values = [r['rms'] for r in runs if not r['stopped']]
            shown = f'{rms:12.6e}' if len(runs) == 1 else f'{min(values):.4e}-{max(values):.4e}'
            if len(values) < len(runs):
                shown += ' (a run stopped)'
            change = '' if previous is None else f'{rms - previous:+11.3e}'
            out(f"{h * 1e3:8.4g} {first['steps']:8d} {shown:>25} {first['peak']:12.6e} "
                f"{first['settling']:13.3f} {change:>11} {first['wall']:9.1f}")
            previous = rms
    return table


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--configs', nargs='+', default=list(DEFAULT_CONFIGS), metavar='NAME',
                        help='configurations in config/, without .yaml '
                             "(default: both examples' proposed runs)")
    parser.add_argument('--duration', type=float, default=20.0,
                        help='simulated seconds per run (default 20)')
    parser.add_argument('--periods', type=float, nargs='+', default=[2.0, 1.0, 0.5, 0.25],
                        help='control periods in ms (default 2 1 0.5 0.25)')
    parser.add_argument('--steady-from', type=float, default=5.0,
                        help='start of the steady-state window in s (default 5)')
    parser.add_argument('--perturb', type=float, nargs='+', default=[], metavar='EPS',
                        help='also run with q(0) moved by +eps, -eps (rad) for each EPS; '
                             'show the RMS range')
    parser.add_argument('--workers', type=int, default=1,
                        help='runs side by side in processes (default 1)')
    args = parser.parse_args(argv)
    if args.duration <= args.steady_from:
        parser.error('--duration must exceed --steady-from')
    missing = [name for name in args.configs if not (ROOT / 'config' / f'{name}.yaml').is_file()]
    if missing:
        parser.error(f'no configuration config/{missing[0]}.yaml')
    if args.workers < 1:
        parser.error('--workers must be at least 1')
    study(args.configs, [p * 1e-3 for p in args.periods], args.duration, args.steady_from,
          args.perturb, args.workers)


if __name__ == '__main__':
    main()

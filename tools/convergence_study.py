#!/usr/bin/env python3
"""Step-size convergence of the proposed controller's closed loop, for both examples of the paper.

Halves the control period h with every substep count fixed, so every internal step (plant RK4,
command filter, compensation xi1) halves with it, and prints per h: the steady RMS of the overall
tracking error OTE = ||q - xd|| (over 5 s to the end), its maximum there, the settling time (from
which on OTE stays below the example's tolerance) and the change of the steady RMS from the
previous row.

    python tools/convergence_study.py [--duration S] [--periods MS [MS ...]] [--steady-from S]
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arm_ftc.blocks import simulate  # noqa: E402
from arm_ftc.parameters import load_parameter_file, resolve  # noqa: E402

# config, settling tolerance on OTE in rad (the tracking claims)
EXAMPLES = (("example1_proposed", 0.1), ("example2_proposed", 0.02))


def settling_time(t, ote, tolerance):
    """First time from which OTE stays below tolerance; nan if it never settles."""
    above = np.nonzero(ote >= tolerance)[0]
    if len(above) == 0:
        return t[0]
    if above[-1] == len(t) - 1:
        return float("nan")
    return t[above[-1] + 1]


def study(name, tolerance, periods, duration, steady_from):
    print(f"\n{name}  (duration {duration:g} s, steady window {steady_from:g} s to end, "
          f"settling tolerance {tolerance:g} rad)")
    header = f"{'h [ms]':>8} {'steps':>7} {'steady RMS':>12} {'max OTE':>12} {'settling [s]':>13} " \
             f"{'dRMS':>11} {'wall [s]':>9}"
    print(header)
    print("-" * len(header))
    previous = None
    for h in periods:
        given = load_parameter_file(ROOT / "config" / f"{name}.yaml")
        given["control_period"] = h
        given["duration"] = duration
        config = resolve(given)
        start = time.perf_counter()
        trajectory = simulate(config)
        wall = time.perf_counter() - start
        t, ote = trajectory.t, trajectory.ote
        window = t >= steady_from
        if trajectory.stop_reason or not window.any():
            print(f"{h * 1e3:8.4g} {len(t):7d}  stopped: {trajectory.stop_reason or 'no steady window'}")
            previous = None
            continue
        rms = float(np.sqrt(np.mean(ote[window] ** 2)))
        peak = float(ote[window].max())
        settle = settling_time(t, ote, tolerance)
        change = "" if previous is None else f"{rms - previous:+11.3e}"
        print(f"{h * 1e3:8.4g} {len(t):7d} {rms:12.6e} {peak:12.6e} {settle:13.3f} {change:>11} {wall:9.1f}",
              flush=True)
        previous = rms


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run (default 20)")
    parser.add_argument("--periods", type=float, nargs="+", default=[2.0, 1.0, 0.5, 0.25],
                        help="control periods in ms (default 2 1 0.5 0.25)")
    parser.add_argument("--steady-from", type=float, default=5.0,
                        help="start of the steady-state window in s (default 5)")
    args = parser.parse_args(argv)
    if args.duration <= args.steady_from:
        parser.error("--duration must exceed --steady-from")
    for name, tolerance in EXAMPLES:
        study(name, tolerance, [p * 1e-3 for p in args.periods], args.duration, args.steady_from)


if __name__ == "__main__":
    main()

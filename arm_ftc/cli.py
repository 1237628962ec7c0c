"""`arm-ftc`: the user-facing command. Each subcommand is a thin shell over a library function."""
import argparse
import sys

from arm_ftc.parameters import ConfigError

# The subcommands import what they run when they run it, so that `arm-ftc params` or a bad
# argument answers without loading rclpy and matplotlib.


PROGRESS_PERIOD = 10.0  # s of wall time between the progress lines of a run off a terminal


def _progress_printer(stream=sys.stderr, clock=None):
    """
    Return progress(step, steps): a bar on a terminal, else a line every PROGRESS_PERIOD s.

    `clock` (default time.monotonic) gives the wall time in s.
    """
    if stream.isatty():
        def show(step, steps):
            stream.write(f'\r  step {step}/{steps} ({100.0 * step / max(steps, 1):5.1f} %)')
            stream.flush()
        return show
    if clock is None:
        import time
        clock = time.monotonic
    shown = [clock()]

    def line(step, steps):
        now = clock()
        if now - shown[0] >= PROGRESS_PERIOD and step < steps:
            shown[0] = now
            print(f'sim: step {step} of {steps} ({100.0 * step / max(steps, 1):.0f} %)',
                  file=stream, flush=True)
    return line


def cmd_sim(args):
    from arm_ftc.parameters import load_config
    from arm_ftc.runner import run_graph
    overrides = {'duration': args.duration} if args.duration is not None else {}
    output = None if args.no_record else (args.output or default_output(args.params_file))
    if args.join_network and args.transport == 'in_process':
        print('arm-ftc sim: --transport in_process keeps every message inside the process; '
              '--join-network needs dds', file=sys.stderr)
        return 2
    config = load_config(args.params_file, overrides)
    mode = ('lockstep' if config['lockstep'] else
            f"free-running at real_time_factor {config['real_time_factor']:g}")
    print(f"sim: {args.params_file}: {config.steps} steps of {config['control_period']:g} s, "
          f"{mode}, {f'bag {output}' if output else 'no bag'}", file=sys.stderr, flush=True)
    result = run_graph(args.params_file, overrides, output=output, overwrite=True,
                       join_network=args.join_network, executor=args.executor,
                       transport=args.transport, progress=_progress_printer())
    if sys.stderr.isatty():
        sys.stderr.write('\n')
    print(result.summary())
    if output is not None:
        print(f'bag: {output}')
    if result.interrupted:
        import signal
        return 128 + int(getattr(signal, result.interrupted))
    return 1 if result.fault else 0


def default_output(params_file):
    """Return the bag directory of a run of `params_file`: output/<its name>."""
    from pathlib import Path
    return str(Path('output') / Path(params_file).stem)


def cmd_loop(args):
    """Run the ROS-free closed loop, for comparison and for users without ROS."""
    import time

    from arm_ftc.blocks import simulate
    from arm_ftc.parameters import load_config
    import numpy as np
    config = load_config(args.params_file,
                         {'duration': args.duration} if args.duration is not None else None)
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    ote, t = trajectory.ote, trajectory.t
    steady = np.sqrt(np.mean(ote[t >= 5] ** 2)) if t[-1] >= 5 else float('nan')
    print(f"steps {len(t)}  sim time {len(t) * config['control_period']:.3f} s  "
          f'wall time {wall:.3f} s  final OTE {ote[-1]:.3g} rad  '
          f'RMS OTE after 5 s {steady:.3g} rad'
          + (f'  STOPPED: {trajectory.stop_reason}' if trajectory.stop_reason else ''))
    return 1 if trajectory.stop_reason else 0


def cmd_params(args):
    from arm_ftc.parameters import describe_markdown
    print(describe_markdown())
    return 0


def _analysis_errors(command):
    """Wrap an analysis command: a ReportError is one line on stderr and exit status 2."""
    from arm_ftc.analysis.report import ReportError

    def run(args):
        try:
            return command(args)
        except ReportError as error:
            print(f'arm-ftc {args.command}: {error}', file=sys.stderr)
            return 2
    return run


def cmd_report(args):
    import json

    from arm_ftc.analysis.report import format_run, report
    run, paths = report(args.bag, args.out, band=args.band, start=args.start)
    if args.json:
        print(json.dumps(dict(run.metrics.to_dict(), bag=str(run.bag),
                              figures={k: str(p) for k, p in paths.items()}), indent=2))
    else:
        print(format_run(run.metrics))
        print()
        print('figures: ' + '  '.join(str(p) for p in paths.values()))
    return 0


def cmd_compare(args):
    import json

    from arm_ftc.analysis.report import compare, format_compare, lowest_steady_rms
    runs, path = compare(args.bags, args.out, band=args.band, start=args.start)
    if args.json:
        best = lowest_steady_rms(runs)
        print(json.dumps({'runs': [dict(r.metrics.to_dict(), bag=str(r.bag)) for r in runs],
                          'lowest_steady_rms': best.name if best else None,
                          'figure': str(path)}, indent=2))
    else:
        print(format_compare(runs))
        print()
        print(f'figure: {path}')
    return 0


def cmd_reproduce(args):
    from arm_ftc.analysis.report import format_compare, reproduce, RUN_SETS
    examples = RUN_SETS[args.runs]
    path, loaded, faults = reproduce(args.out, duration=args.duration, band=args.band,
                                     start=args.start, config_dir=args.config_dir,
                                     executor=args.executor, examples=examples)
    for example, names in examples.items():
        runs = [loaded[n] for n in names if n in loaded]
        if runs:
            print(f'{example}')
            print(format_compare(runs))
            print()
    for name, fault in faults.items():
        if fault:
            print(f'{name}: {fault}', file=sys.stderr)
    print(f'report: {path}')
    return 1 if any(faults.values()) else 0


def cmd_bench(args):
    from arm_ftc.benchmark.run import main as bench_main
    if args.repeats < 1:
        print('arm-ftc bench: --repeats must be at least 1', file=sys.stderr)
        return 2
    return bench_main(args.json, repeats=args.repeats,
                      quick=args.quick, config_dir=args.config_dir)


def add_bench_command(sub):
    """Add `arm-ftc bench` to the subcommands `sub`."""
    bench = sub.add_parser(
        'bench', help='benchmark: loop speed in each placement, recording, report, memory')
    bench.add_argument('--json', default='output/bench.json', metavar='FILE',
                       help='where to write the figures (default output/bench.json)')
    bench.add_argument('--repeats', type=int, default=3, metavar='N',
                       help='runs per timed figure, the median is reported (default 3)')
    bench.add_argument('--quick', action='store_true',
                       help='short runs: a smoke test, figures not meaningful')
    bench.add_argument('--config-dir',
                       help="directory of example1/2_proposed.yaml (default: the package's)")
    bench.set_defaults(func=cmd_bench)


def _analysis_options(parser):
    from arm_ftc.analysis.metrics import DEFAULT_BAND, DEFAULT_START
    parser.add_argument('--band', type=float, default=DEFAULT_BAND,
                        help=f'settling band on the OTE, rad (default {DEFAULT_BAND:g})')
    parser.add_argument('--start', type=float, default=DEFAULT_START,
                        help=f'start of the steady-state window, s (default {DEFAULT_START:g})')


def add_analysis_commands(sub):
    """Add `arm-ftc report`, `compare` and `reproduce` to the subcommands `sub`."""
    report = sub.add_parser('report', help='metrics table and figures of one recorded run')
    report.add_argument('bag', metavar='BAG', help='bag directory (or its .mcap file)')
    report.add_argument('--json', action='store_true', help='print the metrics as JSON')
    report.add_argument('--out', help='figure directory (default BAG/report)')
    _analysis_options(report)
    report.set_defaults(func=_analysis_errors(cmd_report))

    compare = sub.add_parser('compare', help='metrics of several runs side by side, OTE overlay')
    compare.add_argument('bags', metavar='BAG', nargs='+')
    compare.add_argument('--json', action='store_true', help='print the metrics as JSON')
    compare.add_argument('--out', help="figure directory (default <first BAG's parent>/compare)")
    _analysis_options(compare)
    compare.set_defaults(func=_analysis_errors(cmd_compare))

    reproduce = sub.add_parser('reproduce',
                               help="run the paper's eight runs and write OUT/report.md")
    reproduce.add_argument('--out', default='output/reproduce',
                           help='output directory (default output/reproduce)')
    reproduce.add_argument('--duration', type=float,
                           help="override every run's duration, s (the paper: 20)")
    reproduce.add_argument('--config-dir',
                           help="directory of the example*.yaml files (default: the package's)")
    reproduce.add_argument('--executor', choices=('events', 'single'), default='events')
    reproduce.add_argument('--runs', choices=('paper', 'urdf'), default='paper',
                           help="paper: the paper's eight runs (default); urdf: Examples 1 and 2 "
                                'from their URDFs and the six-joint PUMA 560')
    _analysis_options(reproduce)
    reproduce.set_defaults(func=_analysis_errors(cmd_reproduce))


def build_parser():
    """Return the parser of `arm-ftc` and all its subcommands."""
    from arm_ftc.bag.recover import add_arguments, DESCRIPTION
    from arm_ftc.bag.recover import run as run_recover
    from arm_ftc.study import add_study_parser

    parser = argparse.ArgumentParser(prog='arm-ftc', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    sim = sub.add_parser('sim', help='run the node graph in one process')
    sim.add_argument('--params-file', required=True)
    sim.add_argument('--duration', type=float, help='override the configured duration, s')
    sim.add_argument('--output', help='bag directory (default output/<params file name>)')
    sim.add_argument('--no-record', action='store_true', help='run without recording a bag')
    sim.add_argument('--join-network', action='store_true',
                     help="use the environment's ROS network instead of an isolated graph")
    sim.add_argument('--executor', choices=('events', 'single'), default='events')
    sim.add_argument('--transport', choices=('in_process', 'dds'),
                     help='how the nodes exchange messages: in_process (the default for an '
                          'isolated graph) or dds (as between processes; always with '
                          '--join-network)')
    sim.set_defaults(func=cmd_sim)

    loop = sub.add_parser('loop', help='run the ROS-free closed loop')
    loop.add_argument('--params-file', required=True)
    loop.add_argument('--duration', type=float)
    loop.set_defaults(func=cmd_loop)

    params = sub.add_parser('params', help='print the parameter reference (Markdown)')
    params.set_defaults(func=cmd_params)
    add_analysis_commands(sub)
    add_bench_command(sub)
    add_study_parser(sub)
    recover = sub.add_parser(
        'recover', help='rewrite the complete chunks of a killed recording as a valid bag',
        description=DESCRIPTION)
    add_arguments(recover)
    recover.set_defaults(func=run_recover)
    return parser


def main(argv=None):
    """Run `arm-ftc ARGS`; return the exit status (2 for a bad parameter or argument)."""
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        print('arm-ftc: interrupted during start-up', file=sys.stderr)
        return 130
    try:
        return args.func(args)
    except ConfigError as error:
        print(f'arm-ftc {args.command}: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'arm-ftc {args.command}: interrupted', file=sys.stderr)
        return 130


def _without_ros_args(argv):
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:
        return argv[:argv.index('--ros-args')], argv[argv.index('--ros-args') + 1:]
    return argv, None


def sim_main(argv=None):
    """Run `ros2 run arm_ftc sim --ros-args --params-file FILE` as `arm-ftc sim`."""
    argv, ros = _without_ros_args(argv)
    if ros is not None:
        if '--params-file' not in ros[:-1]:
            print('sim: give --ros-args --params-file FILE', file=sys.stderr)
            return 2
        argv += ['--params-file', ros[ros.index('--params-file') + 1]]
    return main(['sim', *argv])


def report_main(argv=None):
    """Run `ros2 run arm_ftc report BAG [options]` as `arm-ftc report BAG [options]`."""
    argv, _ = _without_ros_args(argv)  # ros2 run may append ROS arguments; the report takes none
    return main(['report', *argv])


if __name__ == '__main__':
    sys.exit(main())

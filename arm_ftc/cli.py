"""`arm-ftc`: the user-facing command. Each subcommand is a thin shell over a library function."""
import argparse
import math
import sys

# The subcommands import what they run when they run it, so that `arm-ftc --help` or a bad
# argument answers without loading the parameters (numba, through the models), rclpy or
# matplotlib. ConfigError, the one-line refusal of every command, comes with the parameters.


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line: what was wrong, and where help is."""

    def error(self, message):
        self.exit(2, f'{self.prog}: {message} (see {self.prog} --help)\n')


def _number(test, rule):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and test(value)):
            raise argparse.ArgumentTypeError(f'{text!r} is not a number {rule}')
        return value
    parse.__name__ = f'number {rule}'
    return parse


positive = _number(lambda v: v > 0, '> 0')
nonnegative = _number(lambda v: v >= 0, '>= 0')


def positive_int(text):
    """Parse a count: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer >= 1')
    return value


def _writable(option, path):
    """Refuse an output directory that cannot be made or written to, before the work."""
    from arm_ftc.paths import directory_problem
    problem = directory_problem(path) if path is not None else ''
    if problem:
        from arm_ftc.parameters import ConfigError
        raise ConfigError(f'{option} {path!r}: cannot write there: {problem}')


PROGRESS_PERIOD = 10.0  # s of wall time between the progress lines of a run off a terminal


def _progress_printer(stream=None, clock=None):
    """
    Return progress(step, steps): a bar on a terminal, else a line every PROGRESS_PERIOD s.

    `stream` defaults to sys.stderr as it is at the call; `clock` (default time.monotonic)
    gives the wall time in s.
    """
    stream = sys.stderr if stream is None else stream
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
    """
    Run the graph in this process.

    The bag goes to --output, else to the recorder.output its parameters give, else to
    output/<params file name>; an existing bag is replaced only with --overwrite (or
    recorder.overwrite: true).
    """
    from arm_ftc.parameters import ConfigError, GraphParameters
    if args.join_network and args.transport == 'in_process':
        raise ConfigError('--transport in_process keeps every message inside the process; '
                          '--join-network needs dds')
    if args.no_record and (args.output is not None or args.overwrite):
        raise ConfigError('--no-record records nothing: not with '
                          f"{'--output' if args.output is not None else '--overwrite'}")
    if args.output is not None and not args.output.strip():
        raise ConfigError('--output is empty: give the bag directory, or --no-record')
    # Each --params-file, in order, then the ROS arguments: rcl merges every file it is given.
    files = [part for path in args.params_file or () for part in ('--params-file', path)]
    arguments = files + args.ros_args
    overrides = _overrides(args)
    overrides.update(arm_overrides(args))
    arm = _arm_file(args)
    graph = GraphParameters(arguments, overrides)
    if not graph.files and not arm:
        raise ConfigError('give --params-file FILE (or --ros-args --params-file FILE), or '
                          '--urdf FILE (--mjcf FILE)')
    recorder = graph.view('recorder')
    output = None if args.no_record else (
        args.output or recorder.get('recorder.output')
        or default_output(graph.files[0] if graph.files else arm))
    overwrite = args.overwrite or recorder.get('recorder.overwrite') is True
    from arm_ftc.runner import run_graph

    def start_line(config):
        mode = ('lockstep' if config['lockstep'] else
                f"free-running at real_time_factor {config['real_time_factor']:g}")
        print(f"sim: {', '.join(graph.files) or arm}: {config.steps} steps of "
              f"{config['control_period']:g} s, {mode}, "
              f"{f'bag {output}' if output else 'no bag'}", file=sys.stderr, flush=True)

    result = run_graph(None, overrides, output=output, overwrite=overwrite,
                       join_network=args.join_network, executor=args.executor,
                       transport=args.transport, progress=_progress_printer(),
                       ros_args=arguments, on_start=start_line)
    if sys.stderr.isatty():
        sys.stderr.write('\n')
    print(result.summary())
    if output is not None:
        print(f'bag: {output}')
    if result.interrupted:
        return 128 + int(getattr(__import__('signal'), result.interrupted))
    return 1 if result.fault else 0


def _overrides(args):
    """Return what the command line's own flags override: --duration, --xacro-arg."""
    overrides = {'duration': args.duration} if getattr(args, 'duration', None) is not None else {}
    if getattr(args, 'xacro_arg', None):
        overrides['urdf.xacro_args'] = list(args.xacro_arg)
    return overrides


def urdf_overrides(urdf):
    """
    Return the parameters of `--urdf FILE`: model urdf and that file, every other default derived.

    A FILE that exists from the working directory is taken as its absolute path; else it is
    looked for in the package's share directory, as urdf.file is.
    """
    if not urdf:
        return {}
    from pathlib import Path
    path = Path(urdf).expanduser()
    return {'model': 'urdf', 'urdf.file': str(path.resolve()) if path.is_file() else urdf}


def _arm_file(args):
    """Return the file of --urdf or --mjcf (argparse lets only one be given), or None."""
    return getattr(args, 'urdf', None) or getattr(args, 'mjcf', None)


def arm_overrides(args):
    """
    Return the parameters of `--urdf FILE` or `--mjcf FILE`.

    An MJCF is urdf.file too (arm_ftc.parameters.schema says why): the run reads the
    controller's model from it through Pinocchio and, unless plant.engine is set, steps it with
    MuJoCo; `--mjcf` only insists that the file is one, so that a URDF given there is one line.
    """
    if not getattr(args, 'mjcf', None):
        return urdf_overrides(getattr(args, 'urdf', None))
    overrides = urdf_overrides(args.mjcf)
    from arm_ftc.core.models.mjcf import MjcfError, root_tag
    from arm_ftc.parameters import ConfigError, find_package_file
    try:
        path = find_package_file(overrides['urdf.file'], '--mjcf')
    except ConfigError as error:  # "parameter '--mjcf' = 'FILE': what is wrong"
        raise ConfigError(f"--mjcf {args.mjcf!r}: {str(error).split(': ', 1)[1]}") from None
    try:
        tag = root_tag(path)
    except MjcfError as error:
        raise ConfigError(f'--mjcf {args.mjcf!r}: {error}') from None
    if tag != 'mujoco':
        raise ConfigError(f'--mjcf {args.mjcf!r}: not an MJCF file (its root element is '
                          f'<{tag}>, not <mujoco>; a URDF goes with --urdf)')
    return overrides


def run_config(args):
    """Return the whole graph's Config of --params-file and --urdf (either, or both)."""
    from arm_ftc.parameters import ConfigError, GraphParameters
    if not args.params_file and not _arm_file(args):
        raise ConfigError('give --params-file FILE or --urdf FILE (--mjcf FILE)')
    overrides = _overrides(args)
    overrides.update(arm_overrides(args))
    files = [args.params_file] if isinstance(args.params_file, str) else args.params_file or []
    graph = GraphParameters([arg for path in files for arg in ('--params-file', path)],
                            overrides)
    return graph, graph.config()


def default_output(params_file):
    """Return the bag directory of a run of `params_file`: output/<its name>."""
    from pathlib import Path
    return str(Path('output') / Path(params_file).stem)


def cmd_loop(args):
    """Run the ROS-free closed loop, for comparison and for users without ROS."""
    import time

    from arm_ftc.analysis.metrics import DEFAULT_START, fitted_start, ote_unit
    from arm_ftc.blocks import simulate
    from arm_ftc.parameters import check_in_memory, ConfigError
    import numpy as np
    if args.params_file and len(args.params_file) > 1:
        raise ConfigError('--params-file: the loop reads one file; give it once (sim merges '
                          'several, as rcl does)')
    _, config = run_config(args)
    for warning in config.warnings:
        print(f'loop: warning: {warning}', file=sys.stderr)
    check_in_memory(config)
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    ote, t = trajectory.ote, trajectory.t
    start = fitted_start(t, DEFAULT_START)  # a short run: its second half
    steady = np.sqrt(np.mean(ote[t >= start] ** 2))
    unit = ote_unit(getattr(config.model, 'joint_units', ()))
    print(f"steps {len(t)}  sim time {len(t) * config['control_period']:.3f} s  "
          f'wall time {wall:.3f} s  final OTE {ote[-1]:.3g} {unit}  '
          f'RMS OTE after {start:g} s {steady:.3g} {unit}'
          + (f'  STOPPED: {trajectory.stop_reason}' if trajectory.stop_reason else ''))
    return 1 if trajectory.stop_reason else 0


def cmd_config(args):
    """
    Write the full parameter file of a run: every value, and a comment on each derived one.

    To --output, else to stdout; the model's base parameters (count and names) go to stdout
    after it is written, or to stderr when the file goes to stdout.
    """
    from pathlib import Path

    from arm_ftc.parameters import annotated_parameter_file
    graph, config = run_config(args)
    name = Path(_arm_file(args) or args.params_file).name
    header = (f'# The parameters of a run of {name}, as `arm-ftc config` wrote them. A value '
              'with a comment above it\n# was derived from the arm (docs/urdf.md): the comment '
              'says where from and what to change.\n# Edit this file and run it: '
              'arm-ftc sim --params-file THIS (or loop, ros2 launch ... params_file:=THIS).\n')
    text = header + annotated_parameter_file(config, graph.given())
    model = config.model
    summary = (f'{model.p} base parameters (theta, urdf.parameters: '
               f"{config.get('urdf.parameters', 'closed form')}): "
               + ', '.join(model.parameter_names))
    for warning in config.warnings:
        print(f'config: warning: {warning}', file=sys.stderr)
    if args.output:
        Path(args.output).write_text(text)
        print(f'wrote {args.output}: {len(config)} parameters, {len(config.derived)} derived '
              'from the arm')
        print(summary)
    else:
        sys.stdout.write(text)
        print(summary, file=sys.stderr)
    return 0


def cmd_params(args):
    from arm_ftc.parameters import describe_markdown
    print(describe_markdown())
    return 0


def _analysis_errors(command):
    """Wrap an analysis command: a ReportError is one line on stderr and exit status 2."""
    def run(args):
        from arm_ftc.analysis.report import ReportError  # it loads matplotlib: not at parsing
        try:
            return command(args)
        except ReportError as error:
            print(f'arm-ftc {args.command}: {error}', file=sys.stderr)
            return 2
    return run


def cmd_report(args):
    import json

    if args.video:  # before MuJoCo is imported: it reads MUJOCO_GL then
        from arm_ftc.analysis.video import headless_default
        headless_default()
    from arm_ftc.analysis.report import format_run, report
    _writable('--out', args.out)
    run, paths = report(args.bag, args.out, band=args.band, start=args.start,
                        video=args.video)
    if run.video_skipped:  # on stderr, so that --json stays one JSON document
        print(f'report: video skipped: {run.video_skipped}', file=sys.stderr)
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
    _writable('--out', args.out)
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
    _writable('--out', args.out)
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
    from pathlib import Path

    from arm_ftc.benchmark import EXAMPLES
    from arm_ftc.parameters import ConfigError
    if Path(args.json).is_dir():  # checked before the timings, which take minutes
        raise ConfigError(f'--json {args.json!r}: is a directory; give the file to write')
    _writable('--json', str(Path(args.json).parent))
    from arm_ftc.benchmark.run import main as bench_main
    if args.base and not (Path(args.base) / 'arm_ftc' / 'blocks.py').is_file():
        raise ConfigError(f'--base {args.base!r}: not a checkout of arm_ftc (no arm_ftc/blocks.py '
                          'in it); make one with `git worktree add DIR COMMIT`')
    return bench_main(args.json, repeats=args.repeats, quick=args.quick,
                      config_dir=args.config_dir,
                      examples=tuple(dict.fromkeys(args.example or EXAMPLES)), base=args.base)


def add_bench_command(sub):
    """Add `arm-ftc bench` to the subcommands `sub`."""
    from arm_ftc.benchmark import EXAMPLES
    bench = sub.add_parser(
        'bench', help='benchmark: loop speed in each placement, recording, report, memory',
        description='Time the loop in each placement, recording and the report. The node '
                    'processes run on ROS_DOMAIN_ID when it is set (0..101), else on a domain '
                    'the bench finds free.')
    bench.add_argument('--json', default='output/bench.json', metavar='FILE',
                       help='where to write the figures (default output/bench.json)')
    bench.add_argument('--repeats', type=positive_int, default=3, metavar='N',
                       help='runs per timed figure, the median is reported (default 3)')
    bench.add_argument('--quick', action='store_true',
                       help='a smoke test, figures not meaningful: every section runs a few '
                            'dozen steps; the node processes start once (no short run, so '
                            'their time per step includes the start-up); all arms are timed '
                            'in one child; the real-time section runs in one process only')
    bench.add_argument('--example', action='append', choices=EXAMPLES, metavar='NAME',
                       help='time only this example, one of %(choices)s; repeat it for more '
                            '(default: all)')
    bench.add_argument('--config-dir',
                       help="directory of example1/2_proposed.yaml (default: the package's)")
    bench.add_argument('--base', metavar='CHECKOUT',
                       help='a checkout of arm_ftc (e.g. a git worktree of an older commit) whose '
                            "core is timed beside this one's, arm by arm")
    bench.set_defaults(func=cmd_bench)


def _analysis_options(parser):
    from arm_ftc.analysis.metrics import DEFAULT_BAND, DEFAULT_START
    parser.add_argument('--band', type=positive, default=DEFAULT_BAND,
                        help=f'settling band on the OTE, rad (default {DEFAULT_BAND:g})')
    parser.add_argument('--start', type=nonnegative, default=DEFAULT_START,
                        help=f'start of the steady-state window, s (default {DEFAULT_START:g})')


def add_analysis_commands(sub):
    """Add `arm-ftc report`, `compare` and `reproduce` to the subcommands `sub`."""
    report = sub.add_parser('report', help='metrics table and figures of one recorded run')
    report.add_argument('bag', metavar='BAG', help='bag directory (or its .mcap file)')
    report.add_argument('--json', action='store_true', help='print the metrics as JSON')
    report.add_argument('--out', help='figure directory (default BAG/report)')
    report.add_argument('--video', action='store_true',
                        help='also the run rendered by MuJoCo, OUT/mujoco.gif (480x360, ~25 '
                             "fps at the run's speed, <= 250 frames; a GIF, since an MP4 needs "
                             'an encoder the package does not ship); needs an OpenGL context '
                             '(MUJOCO_GL=egl is set when unset and there is no display), else '
                             'skipped with one line')
    _analysis_options(report)
    report.set_defaults(func=_analysis_errors(cmd_report))

    compare = sub.add_parser('compare', help='metrics of several runs side by side, OTE overlay')
    compare.add_argument('bags', metavar='BAG', nargs='+')
    compare.add_argument('--json', action='store_true', help='print the metrics as JSON')
    compare.add_argument('--out', help='figure directory, which gets ote_compare.png (default '
                                       "<first BAG's parent>/compare, which gets "
                                       'ote_<run names>.png)')
    _analysis_options(compare)
    compare.set_defaults(func=_analysis_errors(cmd_compare))

    reproduce = sub.add_parser('reproduce',
                               help="run the paper's eight runs and write OUT/report.md")
    reproduce.add_argument('--out', default='output/reproduce',
                           help='output directory (default output/reproduce)')
    reproduce.add_argument('--duration', type=positive,
                           help="override every run's duration, s (the paper: 20)")
    reproduce.add_argument('--config-dir',
                           help="directory of the example*.yaml files (default: the package's)")
    reproduce.add_argument('--executor', choices=('events', 'single'), default='events')
    reproduce.add_argument('--runs', choices=('paper', 'urdf', 'mujoco'), default='paper',
                           help="paper: the paper's eight runs (default); urdf: Examples 1 and 2 "
                                'from their URDFs and the six-joint PUMA 560; mujoco: Example 1 '
                                'on the model plant and on the MuJoCo plant')
    _analysis_options(reproduce)
    reproduce.set_defaults(func=_analysis_errors(cmd_reproduce))


def cmd_recover(args):
    """Print what recovery kept and lost; exit 1 if it lost anything, 2 on an error."""
    from arm_ftc.bag import recover
    try:
        result = recover(args.broken, args.out, compression=args.compression,
                         overwrite=args.overwrite)
    except (OSError, ValueError) as error:
        from arm_ftc.bag.writer import DirectoryTaken
        hint = '; --overwrite replaces it' if isinstance(error, FileExistsError) and not (
            isinstance(error, DirectoryTaken)) else ''
        print(f"arm-ftc recover: {' '.join(str(error).split())}{hint}", file=sys.stderr)
        return 2
    print(f'recovered {result.messages} messages from {result.chunks} intact chunks of '
          f'{args.broken} into {args.out}')
    for topic, count in result.topics.items():
        print(f'  {topic}: {count}')
    for loss in result.losses:
        print(f'lost {loss}')
    print(f'{len(result.losses)} losses: the new bag holds all else' if result.losses else
          'lost nothing')
    return 1 if result.losses else 0


def add_recover_command(sub):
    recover = sub.add_parser(
        'recover', help='write what is intact in a damaged or unfinished bag as a new bag',
        description='Write every intact chunk of a damaged or unfinished MCAP bag (a killed '
                    'recording, a full disk, a bad byte) as a new bag, and list what is lost.')
    recover.add_argument('broken', help='the .mcap file (or its bag directory) to recover')
    recover.add_argument('out', help='the directory of the new bag')
    recover.add_argument('--compression', default='zstd', choices=['zstd', 'lz4', 'none'])
    recover.add_argument('--overwrite', action='store_true', help='replace a bag already in OUT')
    recover.set_defaults(func=cmd_recover)


def _arm_options(parser):
    """Add --urdf FILE and --mjcf FILE, one or the other, to a subcommand's parser."""
    arm = parser.add_mutually_exclusive_group()
    arm.add_argument('--urdf', metavar='FILE', help='run this URDF arm (model urdf): every '
                     'parameter not set is derived from it (docs/urdf.md)')
    arm.add_argument('--mjcf', metavar='FILE', help='run this MJCF arm as --urdf runs a URDF: '
                     "the controller's model is Pinocchio's reading of it, the plant MuJoCo's "
                     '(docs/mujoco.md)')


SIM_EPILOG = """\
The graph: the nodes plant, reference, command_filter, controller and, unless --no-record, the
recorder, in one process, isolated from other ROS processes unless --join-network. Their topics
and parameters: `plant --help` (and the other node executables), `arm-ftc params`. ROS arguments
after --ros-args go to every node, as with `ros2 run`: --params-file FILE (each node reads '/**'
and the section of its full name, as rcl matches it: 'plant' in the root namespace, '/arm1/plant'
under -r __ns:=/arm1, where a section 'plant' is ignored, with a warning), -p [NODE:]NAME:=VALUE
(after the files), -r FROM:=TO (remaps, also -r __ns:=/NAMESPACE); --duration and --output win
over both."""


def build_parser():
    """Return the parser of `arm-ftc` and all its subcommands."""
    from arm_ftc.study import add_study_parser

    parser = Parser(prog='arm-ftc', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    sim = sub.add_parser('sim', help='run the node graph in one process', epilog=SIM_EPILOG,
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         usage='%(prog)s [options] [--ros-args ROS_ARGUMENTS ...]')
    sim.add_argument('--params-file', action='append',
                     help='the ROS 2 parameter file of the run (or give it after --ros-args); '
                          'given more than once, the files are merged in order, as rcl does')
    _arm_options(sim)
    sim.add_argument('--duration', type=positive, help='override the configured duration, s')
    sim.add_argument('--xacro-arg', action='append', metavar='NAME:=VALUE',
                     help='an argument of a xacro urdf.file (repeat for more; urdf.xacro_args)')
    sim.add_argument('--output', help='bag directory (default: recorder.output if the '
                                      'parameters set it, else output/<params file name>)')
    sim.add_argument('--overwrite', action='store_true',
                     help='replace a bag already in the output directory')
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
    loop.add_argument('--params-file', action='append',
                      help='the ROS 2 parameter file of the run')
    _arm_options(loop)
    loop.add_argument('--duration', type=positive, help='override the configured duration, s')
    loop.add_argument('--xacro-arg', action='append', metavar='NAME:=VALUE',
                      help='an argument of a xacro urdf.file (repeat for more; urdf.xacro_args)')
    loop.set_defaults(func=cmd_loop)

    config = sub.add_parser('config', help='write the full parameter file of a run, with a '
                            'comment on each value derived from the arm')
    _arm_options(config)
    config.add_argument('--params-file', help='a parameter file to start from (its values are '
                        'kept; --urdf wins over its urdf.file)')
    config.add_argument('--output', metavar='FILE', help='write it here (default: stdout)')
    config.add_argument('--xacro-arg', action='append', metavar='NAME:=VALUE',
                        help='an argument of a xacro urdf.file (repeat for more; urdf.xacro_args)')
    config.set_defaults(func=cmd_config)

    params = sub.add_parser('params', help='print the parameter reference (Markdown)')
    params.set_defaults(func=cmd_params)
    add_analysis_commands(sub)
    add_bench_command(sub)
    add_study_parser(sub)
    add_recover_command(sub)
    return parser


def split_arguments(argv):
    """Return (the arguments of the program, its ROS arguments) of a command line."""
    if '--ros-args' not in argv:  # nothing to split: the parameters stay unloaded
        return list(argv), []
    from arm_ftc.parameters import split_ros_arguments
    return split_ros_arguments(argv)


def main(argv=None):
    """Run `arm-ftc ARGS`: exit 2 with one line on stderr for any error the user can cause."""
    argv = list(sys.argv[1:] if argv is None else argv)
    program, ros_args = split_arguments(argv)
    try:
        args = build_parser().parse_args(program)
    except KeyboardInterrupt:
        print('arm-ftc: interrupted while starting', file=sys.stderr)
        return 130
    args.ros_args = ros_args
    if '--ros-args' in argv and args.command != 'sim':
        print(f'arm-ftc {args.command}: takes no --ros-args (only sim does)', file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except OSError as error:  # a file or directory the command cannot read or write
        where = f': {error.filename!r}' if error.filename else ''
        print(f'arm-ftc {args.command}: {error.strerror or error}{where}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'arm-ftc {args.command}: interrupted', file=sys.stderr)
        return 130
    except Exception as error:
        from arm_ftc.parameters import ConfigError  # loaded already by whatever raised one
        if not isinstance(error, ConfigError):
            raise
        print(f'arm-ftc {args.command}: {error}', file=sys.stderr)
        return 2


def sim_main(argv=None):
    """Run `ros2 run arm_ftc sim [options] --ros-args ...` as `arm-ftc sim`."""
    return main(['sim', *(sys.argv[1:] if argv is None else argv)])


def report_main(argv=None):
    """Run `ros2 run arm_ftc report BAG [options]` as `arm-ftc report BAG [options]`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # a launch file may append ROS arguments (a node name); the report reads no topic
    return main(['report', *split_arguments(argv)[0]])


if __name__ == '__main__':
    sys.exit(main())

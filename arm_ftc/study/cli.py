"""`arm-ftc study STUDY.yaml [...]`; hooked into arm_ftc.cli by `add_study_parser(sub)`."""
import math
import signal
import sys


def add_study_parser(subparsers):
    """Add the `study` subcommand to `subparsers`; return its parser."""
    from arm_ftc.study.engine import ENGINES
    study = subparsers.add_parser(
        'study', help='run a parameter study (many runs, a table and a report)',
        description='Run every run of a study file (a base parameter file, the parameters to '
                    'vary, the controllers to compare) as isolated node graphs, locally or on a '
                    'Dask cluster; write OUT/results.csv and OUT/report.md. An interrupted study '
                    'resumes where it stopped when started again with the same OUT.')
    study.add_argument('study', metavar='STUDY.yaml', help='the study file (see config/studies/)')
    study.add_argument('--engine', choices=ENGINES, default=None,
                       help='local: a process pool of graphs on this machine (default); '
                            'dask: the same on Dask distributed; batch: batches of runs in '
                            'one vectorised core loop each, on the local pool, a sample of '
                            'them also as graphs and compared; dask-batch: those batches on '
                            'Dask')
    study.add_argument('--address', metavar='ADDR',
                       help='Dask scheduler to run on, e.g. tcp://host:8786 '
                            '(implies --engine dask); without it --engine dask starts a '
                            'LocalCluster')
    study.add_argument('--workers', type=int, metavar='N',
                       help='parallel runs (default: the CPU count); with --address the '
                            'cluster decides')
    study.add_argument('--out', metavar='DIR',
                       help='output folder (default output/studies/<study name>)')
    study.add_argument('--keep-bags', action='store_true', help="keep each run's bag in OUT/bags/")
    study.add_argument('--duration', type=float, metavar='S',
                       help="override every run's duration, s")
    study.add_argument('--timeout', type=float, metavar='S',
                       help='wall seconds a run may take before it is killed '
                            "(default: the study's, else none)")
    study.add_argument('--restart', action='store_true',
                       help="start over: delete OUT's runs of an earlier version of the study, "
                            'or made with another --duration, engine kind (graph or batch) or '
                            '--batch-size (refused without it)')
    study.add_argument('--retry-failed', action='store_true',
                       help='redo stored runs that faulted, timed out or failed, instead of '
                            'keeping them')
    study.add_argument('--batch-size', type=int, metavar='N',
                       help='batch engines: at most N runs per batch (default 128)')
    study.add_argument('--check', type=int, metavar='N',
                       help='batch engines: runs also made as graphs and compared with the '
                            'batch (default 2; 0: none)')
    study.add_argument('--dry-run', action='store_true', help='list the runs and stop')
    study.add_argument('--quiet', action='store_true', help='no progress on stderr')
    study.set_defaults(func=cmd_study)
    return study


def cmd_study(args):
    """Run (or with --dry-run list) the study `args` names; return the exit status."""
    from arm_ftc.study.run import run_study
    from arm_ftc.study.spec import iter_runs, load_study, StudyError
    from arm_ftc.study.table import cell
    engine = args.engine or ('dask' if args.address else 'local')
    if args.address and engine == 'batch':
        engine = 'dask-batch'
    if args.address and engine not in ('dask', 'dask-batch'):
        raise StudyError('--address is for --engine dask or batch')
    if (args.batch_size is not None or args.check is not None) and 'batch' not in engine:
        raise StudyError('--batch-size and --check are for --engine batch or dask-batch')
    if args.batch_size is not None and args.batch_size < 1:
        raise StudyError('--batch-size must be at least 1')
    if args.check is not None and args.check < 0:
        raise StudyError('--check must be 0 or more')
    if args.workers is not None and args.workers < 1:
        raise StudyError('--workers must be at least 1')
    for option, value in (('--timeout', args.timeout), ('--duration', args.duration)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise StudyError(f'{option} {value!r}: must be a number > 0')
    study = load_study(args.study, duration=args.duration)
    if args.dry_run:
        for spec in iter_runs(study):
            point = '  '.join(f'{k}={cell(v)}' for k, v in spec.point.items())
            print(f'{spec.index:4d}  {spec.controller:<16} {point}'
                  + (f'  INVALID: {spec.error}' if spec.error else ''))
        return 0

    def terminate(signum, _frame):  # SIGTERM stops a study like Ctrl-C: finished runs are kept
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        outcome = run_study(study, args.out, engine=engine, workers=args.workers,
                            address=args.address, keep_bags=args.keep_bags,
                            timeout=args.timeout, retry_failed=args.retry_failed,
                            batch_size=args.batch_size, check=args.check,
                            restart=args.restart,
                            progress=None if args.quiet else sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, previous)
    counts = outcome.counts
    summary = ', '.join(f'{n} {s}' for s, n in sorted(counts.items()))
    print(f'study {study.name}: {len(outcome.rows)}/{outcome.total} runs ({summary}); '
          f'{outcome.executed} run now, {outcome.reused} already done')
    print(f"table: {outcome.paths['results']}")
    if 'report' in outcome.paths:
        print(f"report: {outcome.paths['report']}")
    if outcome.interrupted:
        print('incomplete: run the same command again to resume', file=sys.stderr)
        return 130
    return 0

"""What each benchmark's command line does with its figures: print the table, save the JSON."""
import argparse
import json
from pathlib import Path
import sys


def log(text):
    """Print a progress line on standard error at once (the table goes to standard output)."""
    print(text, file=sys.stderr, flush=True)


def print_and_save(result, table, json_path=None):
    """Print `table`, the result's text; with `json_path`, write `result` there as JSON."""
    print(table)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=2) + '\n')


def run_arm_bench(module, description, duration, measure, format_result, argv=None):
    """
    Run the command line of a bench that times arms from the package's configurations.

    Parse --duration, --repeats, --json and --config-dir; run `measure(config_dir, duration,
    repeats)`; print and save its figures. Exit 0 when every target is met, 1 when one is not,
    2 for a bad argument.
    """
    parser = argparse.ArgumentParser(prog=f'python -m {module}', description=description)
    parser.add_argument('--duration', type=float, default=duration, help='simulated s per run')
    parser.add_argument('--repeats', type=int, default=3, help='repeats; the median is reported')
    parser.add_argument('--json', help='write the figures to this file')
    parser.add_argument('--config-dir',
                        help="directory of the configurations (default: the package's)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.duration <= 0:
        print(f'{module}: --repeats must be >= 1 and --duration > 0', file=sys.stderr)
        return 2
    result = measure(args.config_dir, args.duration, args.repeats)
    print_and_save(result, format_result(result), args.json)
    return 0 if all(result['targets_met'].values()) else 1

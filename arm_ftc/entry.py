"""
The console scripts: `arm-ftc`, `sim`, `report` and one per node (setup.py).

Each imports its real module only when called, inside a guard, so that Ctrl-C while Python
imports rclpy and numpy (a second or more on a loaded machine) ends the program with exit
status 130 and one line, as Ctrl-C does later, instead of a KeyboardInterrupt traceback. This
module imports nothing else for the same reason.

`python -m arm_ftc.entry NAME ARGS` runs the console script NAME as installed.
"""
import importlib
import os
import sys

TARGETS = {
    'arm-ftc': 'arm_ftc.cli:main',
    'sim': 'arm_ftc.cli:sim_main',
    'report': 'arm_ftc.cli:report_main',
    'plant': 'arm_ftc.nodes.plant:main',
    'reference': 'arm_ftc.nodes.reference:main',
    'command_filter': 'arm_ftc.nodes.command_filter:main',
    'controller': 'arm_ftc.nodes.controller:main',
    'recorder': 'arm_ftc.nodes.recorder:main',
}


def launch(name):
    """Import the main of console script `name` and run it; return its exit status."""
    module, _, function = TARGETS[name].partition(':')
    try:  # a middleware rcl cannot load ends the process as rclpy is imported: check it before
        problem = importlib.import_module('arm_ftc.paths').middleware_problem()
        main = None if problem else getattr(importlib.import_module(module), function)
    except KeyboardInterrupt:
        print(f'{name}: interrupted while starting', file=sys.stderr)
        return 130
    if problem:
        print(f'{name}: {problem}', file=sys.stderr)
        return 2
    try:
        return main()
    except KeyboardInterrupt:
        print(f'{name}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (`plant --help | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def arm_ftc():
    """Run `arm-ftc`."""
    return launch('arm-ftc')


def sim():
    """Run `sim`."""
    return launch('sim')


def report():
    """Run `report`."""
    return launch('report')


def plant():
    """Run the plant node."""
    return launch('plant')


def reference():
    """Run the reference node."""
    return launch('reference')


def command_filter():
    """Run the command filter node."""
    return launch('command_filter')


def controller():
    """Run the controller node."""
    return launch('controller')


def recorder():
    """Run the recorder node."""
    return launch('recorder')


if __name__ == '__main__':
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        print(f"usage: python -m arm_ftc.entry {{{','.join(TARGETS)}}} [ARGS ...]",
              file=sys.stderr)
        sys.exit(2)
    sys.argv = [sys.argv[1]] + sys.argv[2:]
    sys.exit(launch(sys.argv[0]))

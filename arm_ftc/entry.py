"""
The executables' entry points (setup.py): each loads its command only inside a Ctrl-C guard.

Loading a node imports rclpy and numpy, which takes a second; a Ctrl-C meanwhile would end in a
KeyboardInterrupt traceback raised from some import. Here it ends with one line and status 130,
as it does once the command runs (nodes.common.run_node, cli.main). This module imports nothing
heavy itself, so the guard is in place from the executable's first line.
"""
import importlib
import sys

# executable: (module, function)
COMMANDS = {
    'plant': ('arm_ftc.nodes.plant', 'main'),
    'reference': ('arm_ftc.nodes.reference', 'main'),
    'command_filter': ('arm_ftc.nodes.command_filter', 'main'),
    'controller': ('arm_ftc.nodes.controller', 'main'),
    'recorder': ('arm_ftc.nodes.recorder', 'main'),
    'sim': ('arm_ftc.cli', 'sim_main'),
    'report': ('arm_ftc.cli', 'report_main'),
    'arm-ftc': ('arm_ftc.cli', 'main'),
}


def run(executable):
    """Load and run the command of `executable`; return its exit status."""
    module, function = COMMANDS[executable]
    try:
        command = getattr(importlib.import_module(module), function)
    except KeyboardInterrupt:
        print(f'{executable}: interrupted during start-up', file=sys.stderr)
        return 130
    return command()


def plant():
    return run('plant')


def reference():
    return run('reference')


def command_filter():
    return run('command_filter')


def controller():
    return run('controller')


def recorder():
    return run('recorder')


def sim():
    return run('sim')


def report():
    return run('report')


def arm_ftc():
    return run('arm-ftc')

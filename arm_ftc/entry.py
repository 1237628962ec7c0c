"""
The console scripts: `arm-ftc`, `sim`, `report` and one per node (setup.py).

Each imports its real module only when called, inside a guard, so that Ctrl-C while Python
imports rclpy and numpy (a second or more on a loaded machine) ends the program with one line
and exit status 130, as Ctrl-C does later, instead of a traceback:

- While the module is imported, SIGINT, SIGTERM and SIGHUP are blocked (held pending by the
  kernel): a signal cannot land inside a C extension's initialisation, which may turn the
  KeyboardInterrupt into another error (numpy's "PyCapsule_Import could not import module
  datetime"). Once the imports are done, a pending signal ends the program: one line,
  128 + the signal's number.
- While the program starts (its own deferred imports, before a node or the runner takes the
  signals over), SIGINT raises KeyboardInterrupt as usual and is noted: an exception of any
  kind that escapes after it is that Ctrl-C's, one line and 130.

A signal in the interpreter's own start-up, before this module runs (site and the .pth hooks,
some tens of ms; twice where ros-wheels-bootstrapper re-executes Python), is CPython's: it
prints "Fatal Python error: init_import_site" and exits 1. No code of the package runs there.

This module imports nothing else for the same reason.

`python -m arm_ftc.entry NAME ARGS` runs the console script NAME as installed.
"""
import importlib
import os
import signal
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
# blocked while the module is imported (SIGHUP where there is one)
HELD = tuple(getattr(signal, name) for name in ('SIGINT', 'SIGTERM', 'SIGHUP')
             if hasattr(signal, name))


def held(load):
    """
    Call `load()` with HELD blocked; return (its value, the first signal that came, or None).

    The signals that came meanwhile are taken from the pending set, so none is delivered late.
    Where they cannot be held and taken back (no pthread_sigmask or sigtimedwait), call as is.
    """
    try:
        if not hasattr(signal, 'sigtimedwait'):  # not POSIX enough to take them back
            raise AttributeError('sigtimedwait')
        before = signal.pthread_sigmask(signal.SIG_BLOCK, HELD)
    except (AttributeError, OSError, ValueError):
        return load(), None
    try:
        value = load()
    finally:
        pending = signal.sigpending() & set(HELD)
        for _ in pending:
            signal.sigtimedwait(pending, 0)
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
    first = signal.SIGINT if signal.SIGINT in pending else min(pending, default=None)
    return value, first


def interrupted_line(name, signum, when='while starting'):
    """Return the one line of a program `name` that `signum` stopped."""
    how = 'interrupted' if signum == signal.SIGINT else (
        f'interrupted by {signal.Signals(signum).name}')
    return f'{name}: {how} {when}'.rstrip()


def launch(name):
    """Import the main of console script `name` and run it; return its exit status."""
    module, _, function = TARGETS[name].partition(':')

    def load():
        # a middleware rcl cannot load ends the process as rclpy is imported: check it before
        problem = importlib.import_module('arm_ftc.paths').middleware_problem()
        return problem, None if problem else getattr(importlib.import_module(module), function)

    try:
        (problem, main), pending = held(load)
    except KeyboardInterrupt:  # signals could not be held
        problem, main, pending = None, None, signal.SIGINT
    if pending is not None:
        print(interrupted_line(name, pending), file=sys.stderr)
        return 128 + pending
    if problem:
        print(f'{name}: {problem}', file=sys.stderr)
        return 2
    noted = []
    previous = signal.getsignal(signal.SIGINT)

    def note(signum, _frame):
        noted.append(signum)
        raise KeyboardInterrupt  # as Python's own handler does

    if previous is signal.default_int_handler:
        signal.signal(signal.SIGINT, note)
    try:
        return main()
    except KeyboardInterrupt:
        print(interrupted_line(name, signal.SIGINT, ''), file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (`plant --help | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception:
        if not noted:
            raise
        # a Ctrl-C that landed in an import or a C call the program makes while it starts
        print(interrupted_line(name, signal.SIGINT), file=sys.stderr)
        return 130
    finally:
        if signal.getsignal(signal.SIGINT) is note:
            signal.signal(signal.SIGINT, previous)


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

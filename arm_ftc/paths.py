"""Checks of the files and directories a command will write, made before any work starts."""
import os
from pathlib import Path


def directory_problem(path):
    """
    Return why a directory at `path` could not be created or written to, or '' when it can.

    Nothing is created: the nearest existing ancestor must be a writable directory.
    """
    if not str(path).strip():  # before Path(), which reads '' as '.'
        return 'the path is empty'
    path = Path(path)
    existing = path
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        return f'{str(existing)!r} is a file, not a directory'
    if not os.access(existing, os.W_OK | os.X_OK):
        return f'{str(existing)!r} is not writable'
    return ''


MAX_DOMAIN_ID = 232  # the highest domain whose DDS ports fit below 65536 (rmw's own limit)


def ros_environment_problem(environ=None):
    """
    Return what in the environment would stop ROS from starting, on one line, or ''.

    Checked before rclpy.init, whose own errors are a DDS line and exit 1, or a bare errno:
    ROS_DOMAIN_ID (an integer 0..232) and the log directory rcl writes to (ROS_LOG_DIR, else
    ROS_HOME/log, else HOME/.ros/log), which must be writable.
    """
    environ = os.environ if environ is None else environ
    domain = environ.get('ROS_DOMAIN_ID', '').strip()
    if domain and not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        return (f'ROS_DOMAIN_ID={domain[:40]!r}: must be an integer from 0 to {MAX_DOMAIN_ID} '
                '(0 to 101 keeps clear of the ephemeral ports); set one, or unset it')
    if environ.get('ROS_LOG_DIR'):
        folder, variable = environ['ROS_LOG_DIR'], 'ROS_LOG_DIR'
    elif environ.get('ROS_HOME'):
        folder, variable = str(Path(environ['ROS_HOME']) / 'log'), 'ROS_HOME'
    elif environ.get('HOME'):
        folder, variable = str(Path(environ['HOME']) / '.ros' / 'log'), 'HOME'
    else:
        return ('HOME is not set, nor ROS_HOME or ROS_LOG_DIR: rcl writes its logs under '
                'HOME/.ros/log; set HOME, or ROS_LOG_DIR to a writable directory')
    problem = directory_problem(folder)
    if problem:
        return (f'{variable}: the ROS log directory {folder!r} cannot be written ({problem}); '
                'set ROS_LOG_DIR to a writable directory')
    return ''


def middleware_problem(environ=None):
    """
    Return why RMW_IMPLEMENTATION names no installed middleware, on one line, or ''.

    Checked before rclpy is imported: rcl, once loaded, ends the process with exit status 102
    when the middleware it is asked for is not the one it finds. The library must be on the
    library path (LD_LIBRARY_PATH, each AMENT_PREFIX_PATH's lib); with neither set, nothing is
    checked.
    """
    environ = os.environ if environ is None else environ
    rmw = environ.get('RMW_IMPLEMENTATION', '').strip()
    folders = [Path(p) for p in environ.get('LD_LIBRARY_PATH', '').split(os.pathsep) if p]
    folders += [Path(p) / 'lib' for p in environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p]
    if not rmw or not folders or any((f / f'lib{rmw}.so').is_file() for f in folders):
        return ''
    found = sorted({p.name[3:-3] for f in folders if f.is_dir() for p in f.glob('librmw_*_cpp.so')
                    if '__' not in p.name and '_shared_' not in p.name})
    return (f'RMW_IMPLEMENTATION={rmw[:40]!r}: no such middleware is installed (no lib{rmw[:40]}'
            f".so on the library path); use {' or '.join(found) or 'an installed one'}, or "
            'unset it')

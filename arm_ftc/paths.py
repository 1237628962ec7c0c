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

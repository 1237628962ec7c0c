"""The package's Python passes ament_flake8, as in the ROS 2 examples' packages."""
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parent.parent
# What colcon leaves when the checkout itself is built as a workspace: copies and generated code.
# ament_flake8 skips folders whose names start with '.' or '_' (.venv) by itself.
COLCON_FOLDERS = ('build', 'install', 'log')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    monkeypatch.chdir(ROOT)  # ament_flake8 checks the working directory, the package's root
    rc, errors = main_with_errors(argv=['--exclude', *(str(ROOT / f) for f in COLCON_FOLDERS)])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)

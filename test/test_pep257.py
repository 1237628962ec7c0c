"""The package's docstrings pass ament_pep257, as in the ROS 2 examples' packages."""
from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parent.parent
# What colcon leaves when the checkout itself is built as a workspace: copies and generated code.
# pydocstyle skips folders whose names start with '.' or '_' (.venv) by itself.
COLCON_FOLDERS = ('build', 'install', 'log')


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    # The package's root, tests included: the ROS template's ['.', 'test'] names test/ twice,
    # and pydocstyle would check each test file twice (as ./test/x.py and as test/x.py).
    monkeypatch.chdir(ROOT)
    rc = main(argv=['.', '--exclude', *(str(ROOT / f) for f in COLCON_FOLDERS)])
    assert rc == 0, 'Found code style errors / warnings'

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"
sys.path.insert(0, str(ROOT))


@pytest.fixture
def config_path():
    return lambda name: str(CONFIG / f"{name}.yaml")


def subprocess_env(**extra):
    """Environment for a child Python that imports this checkout's arm_ftc."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env

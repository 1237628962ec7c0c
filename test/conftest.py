import os
from pathlib import Path
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
sys.path.insert(0, str(ROOT))


@pytest.fixture
def config_path():
    return lambda name: str(CONFIG / f'{name}.yaml')


def subprocess_env(**extra):
    """Environment for a child Python that imports this checkout's arm_ftc."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    env.update(extra)
    return env


def sigkill_writer(script, directory):
    """Run `script` (Python source that writes a bag into argv[1] and prints READY) in a child,
    SIGKILL it once it is ready, and return the unfinished .mcap it leaves."""
    import signal
    import subprocess
    proc = subprocess.Popen([sys.executable, '-c', script, str(directory)], stdout=subprocess.PIPE,
                            env=subprocess_env(), text=True)
    try:
        assert proc.stdout.readline().strip() == 'READY'
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (Path(directory) / 'metadata.yaml').exists()
    return Path(directory) / f'{Path(directory).name}_0.mcap'

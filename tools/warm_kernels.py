"""
Compile the core's numba kernels once, into their on-disk cache, for every shipped configuration.

numba compiles a kernel on its first call with given argument types and caches the machine code
beside the module (core.compiled). Without this, the first processes of a run or of the test
suite each spend seconds compiling at once; `make venv` runs this after installing, so that
they load the cache instead. Run as `python tools/warm_kernels.py` from the checkout: it warms
the checkout's modules, then, in a child started outside the checkout, the installed copy.
"""
import os
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parent.parent
# A few steps of each: enough to call every kernel of the run with its argument types.
DURATION = 0.005
VARIANTS = ({}, {'command_filter.discretisation': 'implicit'})


def warm():
    """Run every shipped configuration (explicit and implicit filter) for a few steps."""
    from arm_ftc.blocks import simulate
    from arm_ftc.core.compiled import load_compiler
    from arm_ftc.parameters import load_config, to_parameter_file
    from arm_ftc.study.batch import run_batch
    load_compiler()  # its kernel too (nodes.common.run_node)
    for path in sorted((ROOT / 'config').glob('*.yaml')):
        for variant in VARIANTS:
            config = load_config(str(path), {'duration': DURATION, **variant})
            simulate(config)
            # and as two runs of a study's batch engine: the kernels with a run axis
            text = to_parameter_file(config)
            runs = [{'index': i, 'key': str(i), 'params_yaml': text, 'name': f'warm{i}'}
                    for i in range(2)]
            run_batch({'runs': runs, 'band': 0.1, 'start': 0.0, 'bins': 2})


def main():
    """Warm the modules this interpreter imports, then the installed copy's, if it has one."""
    if '--installed' in sys.argv:
        warm()
        return 0
    sys.path.insert(0, str(ROOT))
    warm()
    env = {name: value for name, value in os.environ.items() if name != 'PYTHONPATH'}
    with tempfile.TemporaryDirectory() as elsewhere:
        script = (f'import runpy, sys; sys.argv = [{str(__file__)!r}, "--installed"]; '
                  f'sys.path = [p for p in sys.path if p not in ("", {str(ROOT)!r})]; '
                  f'runpy.run_path({str(__file__)!r}, run_name="__main__")')
        return subprocess.call([sys.executable, '-c', script], cwd=elsewhere, env=env)


if __name__ == '__main__':
    sys.exit(main())

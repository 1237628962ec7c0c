"""
Compile the core's numba kernels once, into their on-disk cache, for every shipped configuration.

numba compiles a kernel on its first call with given argument types and caches the machine code
beside the module (core.compiled). Without this, the first processes of a run or of the test
suite each spend seconds compiling at once; `make venv` runs this after installing, so that
they load the cache instead. Run as `python tools/warm_kernels.py` from the checkout: it warms
the checkout's modules, then gives the installed copy the same cache (`copy_kernels`).

numba keys a cache entry by the content of its module's source (a hash, not its path or time),
by the function's bytecode and by the machine, so an installed copy of an unchanged module loads
the entries compiled for the checkout's: copied, they need no second compile. A copy whose source
differs ignores them and compiles on first use, as without this.
"""
import importlib.machinery
from pathlib import Path
import shutil
import sys

ROOT = Path(__file__).resolve().parent.parent
# A few steps of each: enough to call every kernel of the run with its argument types.
DURATION = 0.005
VARIANTS = ({}, {'command_filter.discretisation': 'implicit'})
CACHE_FILES = ('*.nbi', '*.nbc')  # numba's index and compiled code, in each __pycache__


def warm():
    """Run every shipped configuration (explicit and implicit filter) for a few steps."""
    from arm_ftc.blocks import make_command_filter, simulate
    from arm_ftc.core.compiled import load_compiler
    from arm_ftc.parameters import load_config, to_parameter_file
    from arm_ftc.study.batch import run_batch
    load_compiler()  # its kernel too (nodes.common.run_node)
    for path in sorted((ROOT / 'config').glob('*.yaml')):
        for variant in VARIANTS:
            config = load_config(str(path), {'duration': DURATION, **variant})
            simulate(config)
            # the filter's output map alone, which the controller node evaluates
            output_map = make_command_filter(config)
            output_map.output_from(output_map.state, output_map.state[0].copy())
            # and as two runs of a study's batch engine: the kernels with a run axis
            text = to_parameter_file(config)
            runs = [{'index': i, 'key': str(i), 'params_yaml': text, 'name': f'warm{i}'}
                    for i in range(2)]
            run_batch({'runs': runs, 'band': 0.1, 'start': 0.0, 'bins': 2})


def copy_kernels(source, target):
    """
    Copy numba's cache files of package folder `source` into the same places under `target`.

    Only beside a module whose source is the same file content in both: numba would ignore the
    entries of any other. Returns the number of files copied.
    """
    source, target = Path(source), Path(target)
    copied = 0
    for cache in sorted(source.rglob('__pycache__')):
        folder = cache.parent.relative_to(source)
        files = [f for pattern in CACHE_FILES for f in cache.glob(pattern)]
        modules = {f.name.split('.')[0] for f in files}  # 'backlash' of backlash._play-40...
        same = {m for m in modules if (source / folder / f'{m}.py').is_file()
                and (target / folder / f'{m}.py').is_file()
                and (source / folder / f'{m}.py').read_bytes()
                == (target / folder / f'{m}.py').read_bytes()}
        for file in files:
            if file.name.split('.')[0] in same:
                (target / folder / '__pycache__').mkdir(exist_ok=True)
                shutil.copy2(file, target / folder / '__pycache__' / file.name)
                copied += 1
    return copied


def installed_package():
    """Return the folder of the arm_ftc that a Python outside the checkout imports, or None."""
    path = [p for p in sys.path if p and Path(p).resolve() != ROOT]
    spec = importlib.machinery.PathFinder.find_spec('arm_ftc', path)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def main():
    """Warm the checkout's modules, then copy their cache to the installed copy, if any."""
    sys.path.insert(0, str(ROOT))
    warm()
    installed = installed_package()
    if installed is not None and installed.resolve() != (ROOT / 'arm_ftc').resolve():
        copy_kernels(ROOT / 'arm_ftc', installed)
    return 0


if __name__ == '__main__':
    sys.exit(main())

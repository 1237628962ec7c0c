"""
The compiler of the core's elementwise loops: numba's `njit`, cached on disk, no fast-math.

The loops it compiles are sequential in time (substeps) and run on arrays of a few joints, where
numpy's per-call overhead costs many times the arithmetic; compiled, each is one call per step.
Without fast-math the compiled code does the same IEEE operations in the same order as the
equations read, so results do not depend on the compiler.

Conventions of the kernels (`elementwise`): the state arrays have any shape, e.g. (n,) for one arm
or (runs, n) for a batch of runs, and are updated in place; every other array argument is read
as `x.flat[i % x.size]` for element i of the state, so it holds one value for all, one value per
joint (n,) broadcast over the leading axes, or one value per element (the state's shape).
"""
import numba
import numpy as np


def elementwise(function):
    """Compile a kernel of the core: no Python objects, cached in __pycache__, GIL released."""
    return numba.njit(cache=True, nogil=True)(function)


def inline(function):
    """Compile an equation of one element, inlined into the kernels that call it."""
    return numba.njit(inline='always')(function)


def load_compiler():
    """
    Load numba's compiler state now, which the first kernel call of a process pays otherwise.

    That first call spends most of a second (seconds on a loaded machine) on numba's registries
    before it loads its kernel from the cache: a node run on its own calls this while it waits
    for its peers, so that the graph's first step does not wait for it in each node in turn.
    """
    _fill(np.zeros(1), 0.0)


@elementwise
def _fill(out, value):
    """Write `value` into every element of `out` (the kernel load_compiler calls)."""
    for i in range(out.size):
        out.flat[i] = value


def floats(x):
    """Return x as a float array: x itself when it is an ndarray already, as on the hot paths."""
    return x if type(x) is np.ndarray else np.asarray(x, dtype=float)

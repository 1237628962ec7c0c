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

numba is imported at the first kernel call, not when the core is imported: a process that runs
no kernel (the recorder node, `arm-ftc report`) never loads it. Until then a kernel is a
`Deferred`; its first call compiles it (and the deferred functions it calls) and puts the
compiled kernel in its module in its place, so later calls go to numba directly.
"""
import functools
import types

import numpy as np


class Deferred:
    """A function that numba compiles at its first call, with `options` of `numba.njit`."""

    def __init__(self, function, **options):
        functools.update_wrapper(self, function)
        self.function, self.options, self.kernel = function, options, None

    def __call__(self, *args):
        return (self.kernel or self.load())(*args)

    def load(self):
        """Compile with numba, after the deferred functions this one names; return the kernel."""
        if self.kernel is None:
            import numba
            for namespace, name, called in _deferred_names(self.function):
                namespace[name] = called.load()  # what numba finds there when it types this
            self.kernel = numba.njit(**self.options)(self.function)
            namespace = self.function.__globals__
            for name, value in list(namespace.items()):
                if value is self:
                    namespace[name] = self.kernel  # callers now reach numba's dispatcher
        return self.kernel


def _deferred_names(function):
    """Return (namespace, name, Deferred) of each one `function` names: global, or in a module."""
    names, namespace = function.__code__.co_names, function.__globals__
    found = []
    for name in names:
        value = namespace.get(name)
        if isinstance(value, types.ModuleType):
            found += [(vars(value), a, getattr(value, a)) for a in names
                      if isinstance(getattr(value, a, None), Deferred)]
        elif isinstance(value, Deferred):
            found.append((namespace, name, value))
    return found


def elementwise(function):
    """
    Compile a kernel of the core: no Python objects, cached in __pycache__, GIL released.

    It writes into the arrays it is given and allocates none, so it is compiled without numba's
    reference-counting runtime (NRT): each array argument is then passed as a plain view, not
    wrapped in a counted allocation per call, which is most of a small kernel's call cost. A
    kernel that creates an array is `allocating`.
    """
    return Deferred(function, cache=True, nogil=True, _nrt=False)


def allocating(function):
    """Compile a kernel of the core that creates arrays (with NRT), else as `elementwise`."""
    return Deferred(function, cache=True, nogil=True)


def inline(function):
    """Compile an equation of one element, inlined into the kernels that call it."""
    return Deferred(function, inline='always')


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

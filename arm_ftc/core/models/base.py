"""The interface every arm model implements: the paper's (1) with Properties 1-3."""
from abc import ABC, abstractmethod
import math

from arm_ftc.core.integrator import model_acceleration, rk4
import numpy as np


class ArmModel(ABC):
    """
    A rigid arm  M(q) q'' + C(q, q') q' + G(q) = psi  that is linear in its parameters theta.

    Subclasses give the joint names, the true parameter vector `theta` with its `parameter_names`,
    and M, C, G and the regressor Y with  Y(q, q', v, a) theta = M(q) a + C(q, q') v + G(q).
    C must be the Christoffel form, so that  x^T (dM/dt - 2C) x = 0  (Property 3).
    Arrays in and out are float numpy arrays of length n (matrices n x n, Y n x p). A model
    whose `batched` is True also takes arrays of shape (..., n), runs on leading axes (the
    study's batch engine), and returns (..., n), (..., n, n), (..., n, p).
    """

    batched = False

    joint_names: tuple
    parameter_names: tuple
    theta: np.ndarray

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def p(self) -> int:
        return len(self.parameter_names)

    @abstractmethod
    def mass_matrix(self, q):
        """M(q), symmetric positive definite."""

    @abstractmethod
    def coriolis_matrix(self, q, qd):
        """C(q, q'), such that C(q, q') q' holds the centripetal and Coriolis torques."""

    @abstractmethod
    def gravity_torque(self, q):
        """G(q)."""

    @abstractmethod
    def regressor(self, q, qd, v, a):
        """Y(q, q', v, a), an n x p matrix."""

    def inverse_dynamics(self, q, qd, v, a):
        """M(q) a + C(q, q') v + G(q) from the physical model (not from theta)."""
        return self.mass_matrix(q) @ a + self.coriolis_matrix(q, qd) @ v + self.gravity_torque(q)

    def forward_dynamics(self, q, qd, torque):
        """Return q'' = M^-1 (torque - C q' - G); a model may override it with a closed form."""
        rhs = torque - self.coriolis_matrix(q, qd) @ qd - self.gravity_torque(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def integrate(self, q, qd, torque, h, steps):
        """
        Return (q, q') after `steps` classical RK4 steps of h with the torque held.

        `core.integrator.rk4` on forward_dynamics; a closed-form model runs the same scheme
        compiled with its own acceleration kernel, one call for the whole period.
        """
        return rk4(model_acceleration, q, qd, torque, h, steps, self)

    def kinetic_energy(self, q, qd):
        return 0.5 * qd @ self.mass_matrix(q) @ qd

    def potential_energy(self, q):
        """Potential energy whose gradient is G(q); zero for models without gravity."""
        return 0.0


# Helpers for closed forms written once for one state or for a batch of them: `entries(x)` gives
# x's last-axis entries (floats for a vector, arrays over the leading axes otherwise), the
# formulas run on those, and `assemble` stacks the results back with the entries' axes last. On
# a single state they are the plain-float arithmetic of math.cos and np.array, bit for bit.
def entries(x):
    """Return the entries of x along its last axis: floats, or arrays over the leading axes."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return x.tolist()
    return [x[..., j] for j in range(x.shape[-1])]


def trig(x):
    """Return (cos x, sin x) of a float (math) or of an array (numpy)."""
    if isinstance(x, float):
        return math.cos(x), math.sin(x)
    return np.cos(x), np.sin(x)


def assemble(rows):
    """
    Return an array of `rows` (a list, or a list of lists), their leading axes first.

    Entries may mix floats (a constant such as 0.0) with arrays, which they are broadcast to.
    """
    nested = isinstance(rows[0], (list, tuple))
    flat = [e for row in rows for e in row] if nested else list(rows)
    arrays = [e for e in flat if not isinstance(e, float)]
    if not arrays:
        return np.array(rows)
    if len(arrays) == len(flat) and not nested:
        return np.stack(arrays, axis=-1)
    lead = np.broadcast_shapes(*(np.shape(e) for e in arrays))
    shape = (len(rows), len(rows[0])) if nested else (len(rows),)
    out = np.empty(lead + shape)
    for i, e in enumerate(flat):
        out[(...,) + np.unravel_index(i, shape)] = e
    return out

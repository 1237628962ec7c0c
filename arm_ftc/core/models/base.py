"""The interface every arm model implements: the paper's (1) with Properties 1-3."""
from abc import ABC, abstractmethod

from arm_ftc.core.integrator import model_acceleration, rk4
import numpy as np


class ArmModel(ABC):
    """
    A rigid arm  M(q) q'' + C(q, q') q' + G(q) = psi  that is linear in its parameters theta.

    Subclasses give the joint names, the true parameter vector `theta` with its `parameter_names`,
    and M, C, G and the regressor Y with  Y(q, q', v, a) theta = M(q) a + C(q, q') v + G(q).
    C must be the Christoffel form, so that  x^T (dM/dt - 2C) x = 0  (Property 3).
    Arrays in and out are float numpy arrays of length n (matrices n x n, Y n x p).
    """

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

"""The arm with backlash under a zero-order-hold torque, integrated over each control period."""
import numpy as np

from arm_ftc.core.backlash import Backlash


class Plant:
    """State (q, q') of `model` driven through `backlash`; `step(tau)` advances one period.

    The commanded torque is held over the period (zero-order hold). Backlash is rate independent,
    so its output psi is exact once per sample and is constant over the period too; the rigid-body
    ODE is then smooth within the period and classical RK4 with `substeps` fixed steps is
    fourth-order accurate (tests check energy conservation and step-size convergence).
    """

    def __init__(self, model, backlash: Backlash, period, substeps, initial_position, initial_velocity=None):
        self.model = model
        self.backlash = backlash
        self.period = float(period)
        self.substeps = int(substeps)
        self.q = np.array(initial_position, dtype=float)
        if initial_velocity is None or len(initial_velocity) == 0:
            initial_velocity = np.zeros(model.n)
        self.qd = np.array(initial_velocity, dtype=float)
        self.effort = backlash.output.copy()

    def step(self, torque):
        """Apply torque for one period; return psi, the torque after the backlash."""
        psi = self.backlash.step(np.asarray(torque, dtype=float))
        self.q, self.qd = rk4(self.model.forward_dynamics, self.q, self.qd, psi,
                              self.period / self.substeps, self.substeps)
        self.effort = psi
        return psi


def rk4(acceleration, q, qd, torque, h, steps):
    """Classical RK4 for q'' = acceleration(q, q', torque) with torque constant."""
    half = 0.5 * h
    for _ in range(steps):
        a1 = acceleration(q, qd, torque)
        q2, qd2 = q + half * qd, qd + half * a1
        a2 = acceleration(q2, qd2, torque)
        q3, qd3 = q + half * qd2, qd + half * a2
        a3 = acceleration(q3, qd3, torque)
        q4, qd4 = q + h * qd3, qd + h * a3
        a4 = acceleration(q4, qd4, torque)
        q = q + (h / 6.0) * (qd + 2.0 * qd2 + 2.0 * qd3 + qd4)
        qd = qd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q, qd

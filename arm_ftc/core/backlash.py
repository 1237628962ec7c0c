"""Backlash (2): the play operator on each joint's torque, psi = phi(tau)."""
import numpy as np


class Backlash:
    """
    Per-joint play operator with slope D > 0 and crossings Sr > 0 > Sl.

    The output follows D(tau - Sr) while tau pushes it up on the right branch, D(tau - Sl) while
    tau pulls it down on the left branch, and holds in between:

        psi_k = min(max(psi_{k-1}, D (tau_k - Sr)), D (tau_k - Sl))

    The operator is rate independent, so stepping it once per zero-order-hold sample is exact.
    The paper does not give phi(0); `initial_output` defaults to 0, the gear in the middle of its
    play when tau(0) = 0.
    """

    def __init__(self, slope, right, left, initial_output=None):
        self.slope = np.asarray(slope, dtype=float)
        self.right = np.asarray(right, dtype=float)
        self.left = np.asarray(left, dtype=float)
        if initial_output is None or len(initial_output) == 0:
            initial_output = np.zeros_like(self.slope)
        self.output = np.array(initial_output, dtype=float)

    def step(self, torque):
        """Apply the commanded torque; return (and hold) the torque the gear passes on."""
        self.output = np.minimum(np.maximum(self.output, self.slope * (torque - self.right)),
                                 self.slope * (torque - self.left))
        return self.output

    def disturbance_bound(self):
        """Return lambda of Assumption 2, per joint: |d(tau)| = |phi(tau) - D tau| <= lambda."""
        return np.maximum(self.slope * self.right, -self.slope * self.left)

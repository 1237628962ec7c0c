"""Backlash (2): the play operator on each joint's torque, psi = phi(tau)."""
from arm_ftc.core.compiled import elementwise, floats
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
        output = np.empty(self.output.shape)  # a new array: a reader of the last one keeps it
        _play(self.output, floats(torque), self.slope, self.right, self.left, output)
        self.output = output
        return output

    def disturbance_bound(self):
        """Return lambda of Assumption 2, per joint: |d(tau)| = |phi(tau) - D tau| <= lambda."""
        return np.maximum(self.slope * self.right, -self.slope * self.left)


@elementwise
def _play(last, torque, slope, right, left, out):
    """
    Apply the play operator elementwise (core.compiled), from the outputs `last` into `out`.

    out has the shape of `last`, e.g. (n,) or (runs, n); the torque and the gear's constants
    are read modulo their size.
    """
    for i in range(out.size):
        tau, d = torque.flat[i % torque.size], slope.flat[i % slope.size]
        out.flat[i] = np.minimum(np.maximum(last.flat[i], d * (tau - right.flat[i % right.size])),
                                 d * (tau - left.flat[i % left.size]))

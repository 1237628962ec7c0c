"""The reference trajectory xd(t) and its derivative xd'(t), per joint."""
from arm_ftc.core.compiled import elementwise
import numpy as np


class SinusoidReference:
    """
    xd = offset + amplitude sin(frequency t + phase); frequency in rad/s.

    The paper's xd = (2 sin t, 2 cos t) is amplitude 2, frequency 1, phase (0, pi/2).
    """

    def __init__(self, amplitude, frequency, phase, offset):
        # all four of one shape, e.g. (n,) or (runs, n): xd has it
        self.amplitude, self.frequency, self.phase, self.offset = (
            np.array(a, dtype=float) for a in np.broadcast_arrays(amplitude, frequency, phase,
                                                                  offset))

    def evaluate(self, t):
        xd, xd_dot = np.empty(self.offset.shape), np.empty(self.offset.shape)
        _sinusoid(float(t), self.amplitude, self.frequency, self.phase, self.offset, xd, xd_dot)
        return xd, xd_dot


class SetpointReference:
    """A constant set-point: xd = value, xd' = 0."""

    def __init__(self, value):
        self.value = np.asarray(value, dtype=float)
        self._zero = np.zeros_like(self.value)

    def evaluate(self, t):
        return self.value.copy(), self._zero.copy()


@elementwise
def _sinusoid(t, amplitude, frequency, phase, offset, xd, xd_dot):
    """Write xd = offset + A sin(w t + phase) and xd' = A w cos(w t + phase), elementwise."""
    for i in range(xd.size):
        a, w = amplitude.flat[i % amplitude.size], frequency.flat[i % frequency.size]
        angle = w * t + phase.flat[i % phase.size]
        xd.flat[i] = offset.flat[i % offset.size] + a * np.sin(angle)
        xd_dot.flat[i] = a * w * np.cos(angle)

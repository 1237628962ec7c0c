"""The reference trajectory xd(t) and its derivative xd'(t), per joint."""
import numpy as np


class SinusoidReference:
    """
    xd = offset + amplitude sin(frequency t + phase); frequency in rad/s.

    The paper's xd = (2 sin t, 2 cos t) is amplitude 2, frequency 1, phase (0, pi/2).
    """

    def __init__(self, amplitude, frequency, phase, offset):
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.frequency = np.asarray(frequency, dtype=float)
        self.phase = np.asarray(phase, dtype=float)
        self.offset = np.asarray(offset, dtype=float)

    def evaluate(self, t):
        angle = self.frequency * t + self.phase
        return (self.offset + self.amplitude * np.sin(angle),
                self.amplitude * self.frequency * np.cos(angle))


class SetpointReference:
    """A constant set-point: xd = value, xd' = 0."""

    def __init__(self, value):
        self.value = np.asarray(value, dtype=float)
        self._zero = np.zeros_like(self.value)

    def evaluate(self, t):
        return self.value.copy(), self._zero.copy()

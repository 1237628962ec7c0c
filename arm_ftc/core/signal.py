"""Elementwise helpers shared by the controller and the command filter."""  # noqa: A005
import numpy as np


def sig(x, power):
    """
    Return sig^p(x) = sign(x) |x|^p, elementwise.

    For p = g1/g2 with odd g1, g2 this is the real power x^p the paper writes; sig is defined for
    any real p and is odd, which is why the code uses it instead of np.power.
    """
    return np.sign(x) * np.abs(x) ** power

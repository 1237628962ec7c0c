"""The reference xd(t), xd'(t): values, derivative, the paper's (2 sin t, 2 cos t), set-point."""
import math
from pathlib import Path

from arm_ftc.blocks import make_reference
from arm_ftc.core.reference import SetpointReference, SinusoidReference
from arm_ftc.parameters import load_config
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_sinusoid_values():
    ref = SinusoidReference([2.0, 0.5, 1.0], [1.0, 3.0, 0.25], [0.0, 1.0, -2.0], [0.1, -0.2, 3.0])
    for t in (0.0, 0.3, 1.7, 12.25):
        xd, _ = ref.evaluate(t)
        expected = [0.1 + 2.0 * math.sin(t), -0.2 + 0.5 * math.sin(3.0 * t + 1.0),
                    3.0 + math.sin(0.25 * t - 2.0)]
        np.testing.assert_allclose(xd, expected, rtol=0, atol=1e-14)


def test_sinusoid_derivative_matches_central_difference():
    ref = SinusoidReference([2.0, 0.5, 1.0], [1.0, 3.0, 0.25], [0.0, 1.0, -2.0], [0.1, -0.2, 3.0])
    eps = 1e-5
    for t in np.linspace(0.0, 10.0, 23):
        _, xd_dot = ref.evaluate(t)
        fd = (ref.evaluate(t + eps)[0] - ref.evaluate(t - eps)[0]) / (2 * eps)
        # Central difference error ~ eps^2 |x'''| / 6 plus rounding ~ 1e-16 / eps.
        np.testing.assert_allclose(xd_dot, fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize('name', ['example1_proposed',
                         'example2_proposed', 'example1_baseline_case2'])
def test_paper_reference_from_config(name):
    """Both examples of the paper track xd = (2 sin t, 2 cos t), xd' = (2 cos t, -2 sin t)."""
    ref = make_reference(load_config(CONFIG / f'{name}.yaml'))
    for t in (0.0, 0.5, math.pi / 2, 2.0, 7.3, 19.999):
        xd, xd_dot = ref.evaluate(t)
        np.testing.assert_allclose(xd, [2 * math.sin(t), 2 * math.cos(t)], rtol=0, atol=1e-14)
        np.testing.assert_allclose(xd_dot, [2 * math.cos(t), -2 * math.sin(t)], rtol=0, atol=1e-14)


def test_setpoint():
    ref = SetpointReference([0.3, -1.2])
    for t in (0.0, 1.0, 100.0):
        xd, xd_dot = ref.evaluate(t)
        np.testing.assert_array_equal(xd, [0.3, -1.2])
        np.testing.assert_array_equal(xd_dot, [0.0, 0.0])
    # The caller may scribble on the returned arrays without moving the set-point.
    xd, xd_dot = ref.evaluate(0.0)
    xd[:] = 9.0
    xd_dot[:] = 9.0
    xd, xd_dot = ref.evaluate(1.0)
    np.testing.assert_array_equal(xd, [0.3, -1.2])
    np.testing.assert_array_equal(xd_dot, [0.0, 0.0])


def test_setpoint_from_config_uses_offset():
    ref = make_reference(load_config(CONFIG / 'example1_proposed.yaml',
                                     {'reference.type': 'setpoint',
                                      'reference.offset': [0.5, -0.25]}))
    assert isinstance(ref, SetpointReference)
    xd, xd_dot = ref.evaluate(3.0)
    np.testing.assert_array_equal(xd, [0.5, -0.25])
    np.testing.assert_array_equal(xd_dot, [0.0, 0.0])

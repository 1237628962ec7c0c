"""Backlash (2): the play operator, against hand-computed values and its defining properties."""
from arm_ftc.core.backlash import Backlash
import numpy as np
import pytest


def run(backlash, path):
    """Return the outputs of `backlash` along `path`, one row per sample."""
    return np.array([backlash.step(np.asarray(tau, dtype=float)).copy() for tau in path])


def test_dead_band_holds_output():
    # D = 1, Sr = 1, Sl = -1, phi(0) = 0: any |tau| < 1 leaves the gear where it is.
    b = Backlash([1.0], [1.0], [-1.0])
    out = run(b, [[0.0], [0.5], [0.99], [-0.99], [-0.3], [0.7]])
    assert np.all(out == 0.0)


def test_right_and_left_slopes_and_hold_after_reversal():
    # D = 2, Sr = 0.5, Sl = -1.5 (play width Sr - Sl = 2).
    b = Backlash([2.0], [0.5], [-1.5])
    # Rising beyond Sr: on the right branch, psi = D (tau - Sr).
    for tau, expected in ((0.4, 0.0), (0.5, 0.0), (1.0, 1.0), (2.0, 3.0), (3.0, 5.0)):
        assert b.step(np.array([tau]))[0] == pytest.approx(expected, abs=1e-15)
    # Reversal at tau = 3 (psi = 5): psi holds until tau has crossed the play, tau = 3 - 2 = 1.
    for tau in (2.9, 2.0, 1.5, 1.0):
        assert b.step(np.array([tau]))[0] == pytest.approx(5.0, abs=1e-15)
    # Falling below it: on the left branch, psi = D (tau - Sl).
    for tau, expected in ((0.5, 4.0), (0.0, 3.0), (-2.0, -1.0)):
        assert b.step(np.array([tau]))[0] == pytest.approx(expected, abs=1e-15)
    # Reversal again at tau = -2 (psi = -1): hold up to tau = -2 + 2 = 0, then the right branch.
    for tau, expected in ((-1.0, -1.0), (0.0, -1.0), (0.25, -0.5), (1.0, 1.0)):
        assert b.step(np.array([tau]))[0] == pytest.approx(expected, abs=1e-15)


def test_vectorised_per_joint_parameters():
    D = np.array([1.0, 2.5, 0.7])
    Sr = np.array([1.0, 0.3, 2.0])
    Sl = np.array([-1.0, -0.8, -0.5])
    b = Backlash(D, Sr, Sl)
    tau = np.array([1.5, 1.5, 1.5])
    # Joint 1: 1 (1.5 - 1) = 0.5; joint 2: 2.5 (1.5 - 0.3) = 3; joint 3: 1.5 < Sr = 2, holds 0.
    np.testing.assert_allclose(b.step(tau), [0.5, 3.0, 0.0], atol=1e-15)
    tau = np.array([0.0, 0.0, 0.0])
    # Joint 1: tau in [0.5 + Sl, 0.5 + Sr] = [-0.5, 1.5] holds 0.5;
    # joint 2: psi/D + Sl = 1.2 - 0.8 = 0.4 > 0, left branch 2.5 (0 + 0.8) = 2;
    # joint 3: 0 in [Sl, Sr] holds 0.
    np.testing.assert_allclose(b.step(tau), [0.5, 2.0, 0.0], atol=1e-15)
    tau = np.array([-4.0, -4.0, -4.0])
    np.testing.assert_allclose(b.step(tau), [-3.0, 2.5 * (-3.2), 0.7 * (-3.5)], atol=1e-15)
    # Each joint behaves exactly like a scalar operator with its own parameters.
    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(0.0, 0.7, (400, 3)), axis=0)
    together = run(Backlash(D, Sr, Sl), path)
    for j in range(3):
        alone = run(Backlash(D[j:j + 1], Sr[j:j + 1], Sl[j:j + 1]), path[:, j:j + 1])
        np.testing.assert_array_equal(together[:, j], alone[:, 0])


def test_initial_output_is_respected():
    b = Backlash([1.0, 1.0], [1.0, 1.0], [-1.0, -1.0], initial_output=[0.5, -0.5])
    # tau = 0 is in the play of both joints around their initial outputs.
    np.testing.assert_array_equal(b.step(np.zeros(2)), [0.5, -0.5])
    # An empty initial output means phi(0) = 0.
    assert np.array_equal(Backlash([1.0], [1.0], [-1.0], initial_output=[]).output, [0.0])


def _piecewise_linear(vertices, u):
    """Evaluate at u the path through `vertices` at u = 0, 1, ..., len - 1."""
    return np.interp(u, np.arange(len(vertices)), vertices)


def test_rate_independence():
    """
    Same path, different sampling densities and a time warp: same outputs where they share samples.

    The vertices (the path's turning points) are in every sampling; between them the path is
    monotone, and the play operator's output at the end of a monotone piece does not depend on how
    the piece was traversed.
    """
    D = np.array([1.0, 1.7, 0.4])
    Sr = np.array([1.0, 0.2, 3.0])
    Sl = np.array([-1.0, -0.6, -2.0])
    vertices = np.array([[0.0, 0.0, 0.0], [2.5, 1.0, 4.0], [1.0, -3.0, 0.5], [3.0, 2.0, 8.0],
                         [-4.0, -1.0, -6.0], [-3.5, 0.1, -5.5], [5.0, 4.0, 7.0]])
    m = len(vertices) - 1

    def outputs_at_vertices(u):
        u = np.union1d(u, np.arange(m + 1))  # make sure the vertices are sampled
        path = np.column_stack([_piecewise_linear(vertices[:, j], u) for j in range(3)])
        out = run(Backlash(D, Sr, Sl), path)
        return out[np.searchsorted(u, np.arange(m + 1))]

    coarse = outputs_at_vertices(np.arange(m + 1, dtype=float))  # vertices only
    dense = outputs_at_vertices(np.linspace(0.0, m, 50 * m + 1))
    denser = outputs_at_vertices(np.linspace(0.0, m, 977))
    # Time warp: u = m (t/T)^2 sampled uniformly in t, so the samples cluster at the start.
    t = np.linspace(0.0, 1.0, 613)
    warped = outputs_at_vertices(m * t ** 2)
    np.testing.assert_allclose(dense, coarse, rtol=0, atol=1e-12)
    np.testing.assert_allclose(denser, coarse, rtol=0, atol=1e-12)
    np.testing.assert_allclose(warped, coarse, rtol=0, atol=1e-12)
    # And the path is non-trivial: the outputs moved on every joint.
    assert np.all(np.ptp(coarse, axis=0) > 1.0)


def test_assumption2_disturbance_bound_on_random_paths():
    D = np.array([1.0, 2.0, 0.5])
    Sr = np.array([1.0, 0.25, 3.0])
    Sl = np.array([-1.0, -2.0, -0.5])
    b = Backlash(D, Sr, Sl)
    # lambda = max(D Sr, -D Sl), by hand: (1, 4, 1.5).
    np.testing.assert_allclose(b.disturbance_bound(), [1.0, 4.0, 1.5])
    rng = np.random.default_rng(11)
    worst = np.zeros(3)
    for _ in range(20):
        b = Backlash(D, Sr, Sl)
        path = np.cumsum(rng.normal(0.0, 1.0, (500, 3)), axis=0)
        psi = run(b, path)
        d = np.abs(psi - D * path)
        assert np.all(d <= b.disturbance_bound() + 1e-12)
        worst = np.maximum(worst, d.max(axis=0))
    # The bound is attained on the branch with the larger crossing (it is tight).
    np.testing.assert_allclose(worst, [1.0, 4.0, 1.5], rtol=1e-12)

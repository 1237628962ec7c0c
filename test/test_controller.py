"""The controller against the paper's (14), (16)-(19), written out again here independently."""
import math

from arm_ftc.core.controller import BacksteppingController
from arm_ftc.core.models.two_link import TwoLinkArm
import numpy as np
import pytest


def real_power(x, g1, g2):
    """x^(g1/g2) for odd g1, g2 as the paper writes it: the real g2-th root of x^g1."""
    y = np.asarray(x, dtype=float) ** g1  # odd power keeps the sign
    return np.where(y >= 0, 1.0, -1.0) * np.abs(y) ** (1.0 / g2)


def two_link_regressor(q, qd, v, a):
    """Return Example 1's Y(q, q', v, a), typed from equations.md."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    return np.array([
        [a[0], 2 * c2 * a[0] + c2 * a[1] - s2 * qd[1] * v[0] - s2 * (qd[0] + qd[1]) * v[1], a[1]],
        [0.0, c2 * a[0] + s2 * qd[0] * v[0], a[0] + a[1]],
    ])


GAINS = {'k1': 7.0, 'k2': 4.5, 'phi1': 3.0, 'phi2': 2.0, 'kappa1': 5.0, 'rho': 0.8}


def make(model, gamma=(3, 5), period=1e-3, substeps=10, gain=None, **overrides):
    gains = {**GAINS, **overrides}
    if gain is None:
        gain = np.diag([0.1, 0.2, 0.3])
    return BacksteppingController(model, gamma=gamma, adaptation_gain=gain,
                                  initial_estimate=[1.6, 1.2, 2.0], period=period,
                                  substeps=substeps, **gains)


@pytest.fixture(scope='module')
def model():
    return TwoLinkArm()


def random_inputs(rng):
    return {'q': rng.uniform(-3, 3, 2), 'qd': rng.uniform(-2, 2, 2), 'xd': rng.uniform(-2, 2, 2),
            'xd_dot': rng.uniform(-2, 2, 2), 'x2c': rng.uniform(-2, 2, 2),
            'x2c_dot': rng.uniform(-5, 5, 2), 'xi1': rng.uniform(-0.5, 0.5, 2),
            'theta_hat': rng.uniform(0, 10, 3)}


def test_regressor_matches_the_model(model):
    """Sanity of the test's own Y: Y theta = M a + C v with the true theta (Property 2)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd, v, a = (rng.uniform(-3, 3, 2) for _ in range(4))
        np.testing.assert_allclose(model.regressor(q, qd, v, a), two_link_regressor(q, qd, v, a),
                                   atol=1e-13)
        np.testing.assert_allclose(two_link_regressor(q, qd, v, a) @ model.theta,
                                   model.inverse_dynamics(q, qd, v, a), atol=1e-12)


@pytest.mark.parametrize('gamma', [(3, 5), (7, 9), (5, 7)])
def test_virtual_control_and_torque_follow_16(model, gamma):
    rng = np.random.default_rng(sum(gamma))
    g1, g2 = gamma
    k1, k2, phi1, phi2 = GAINS['k1'], GAINS['k2'], GAINS['phi1'], GAINS['phi2']
    for _ in range(25):
        x = random_inputs(rng)
        c = make(model, gamma=gamma)
        c.xi1 = x['xi1'].copy()
        c.theta_hat = x['theta_hat'].copy()
        alpha1 = c.virtual_control(x['q'], x['xd'], x['xd_dot'])
        x1t = x['q'] - x['xd']                                  # (14)
        v1 = x1t - x['xi1']                                     # (18)
        expected_alpha1 = -k1 * x1t + x['xd_dot'] - phi1 * real_power(v1, g1, g2)   # (16)
        np.testing.assert_allclose(alpha1, expected_alpha1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.v1, v1, atol=1e-15)
        tau = c.step(x['q'], x['qd'], alpha1, x['x2c'], x['x2c_dot'])
        x2t = x['qd'] - x['x2c']                                # (14); v2 = x2~ (18)
        Y = two_link_regressor(x['q'], x['qd'], x['x2c'], x['x2c_dot'])
        expected_tau = -k2 * x2t - phi2 * real_power(x2t, g1, g2) + Y @ x['theta_hat']
        np.testing.assert_allclose(tau, expected_tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.v2, x2t, atol=1e-15)


def test_compensation_and_estimate_advance_per_17_19(model):
    """After step: xi1 follows (19) in Euler substeps; theta^ the ZOH solution of (17)."""
    rng = np.random.default_rng(5)
    k1, kappa1, rho = GAINS['k1'], GAINS['kappa1'], GAINS['rho']
    gain = np.array([[0.3, 0.1, 0.0], [0.1, 0.2, 0.05], [0.0, 0.05, 0.4]])
    h, n_sub = 1e-3, 10
    for _ in range(10):
        x = random_inputs(rng)
        c = make(model, gain=gain, period=h, substeps=n_sub)
        c.xi1 = x['xi1'].copy()
        c.theta_hat = x['theta_hat'].copy()
        alpha1 = c.virtual_control(x['q'], x['xd'], x['xd_dot'])
        c.step(x['q'], x['qd'], alpha1, x['x2c'], x['x2c_dot'])
        xi1 = x['xi1'].copy()
        for _ in range(n_sub):
            xi1 = xi1 + (h / n_sub) * (-k1 * xi1 + (x['x2c'] - alpha1)
                                       - kappa1 * real_power(xi1, 3, 5))
        np.testing.assert_allclose(c.xi1, xi1, rtol=1e-12, atol=1e-15)
        # (17) over one period with Y, v2 held, by a matrix exponential of our own (Taylor series).
        Y = two_link_regressor(x['q'], x['qd'], x['x2c'], x['x2c_dot'])
        v2 = x['qd'] - x['x2c']
        theta = _affine_flow(-2 * rho * gain, -gain @ (Y.T @ v2), x['theta_hat'], h)
        np.testing.assert_allclose(c.theta_hat, theta, rtol=1e-12, atol=1e-14)


def _affine_flow(A, b, x0, t):
    """Solve x' = A x + b at t by the exponential of the augmented matrix [[A, b], [0, 0]]."""
    p = len(x0)
    aug = np.zeros((p + 1, p + 1))
    aug[:p, :p], aug[:p, p] = A * t, b * t
    term, total = np.eye(p + 1), np.eye(p + 1)
    for k in range(1, 40):
        term = term @ aug / k
        total = total + term
    return total[:p, :p] @ x0 + total[:p, p]


def test_baseline_reduces_to_the_linear_law(model):
    """phi1 = phi2 = kappa1 = 0: alpha1 = -k1 x1~ + xd', tau = -k2 x2~ + Y theta^, xi1 linear."""
    rng = np.random.default_rng(9)
    k1, k2, h, n_sub = 10.0, 15.0, 1e-3, 10
    for _ in range(10):
        x = random_inputs(rng)
        c = make(model, k1=k1, k2=k2, phi1=0.0, phi2=0.0, kappa1=0.0, period=h, substeps=n_sub)
        c.xi1 = x['xi1'].copy()
        c.theta_hat = x['theta_hat'].copy()
        alpha1 = c.virtual_control(x['q'], x['xd'], x['xd_dot'])
        np.testing.assert_allclose(
            alpha1, -k1 * (x['q'] - x['xd']) + x['xd_dot'], rtol=1e-13, atol=1e-13)
        tau = c.step(x['q'], x['qd'], alpha1, x['x2c'], x['x2c_dot'])
        Y = two_link_regressor(x['q'], x['qd'], x['x2c'], x['x2c_dot'])
        np.testing.assert_allclose(
            tau, -k2 * (x['qd'] - x['x2c']) + Y @ x['theta_hat'], rtol=1e-13, atol=1e-12)
        # Linear recursion xi+ = a xi + s e, a = 1 - k1 s, over N substeps, in closed form.
        s = h / n_sub
        a = 1.0 - k1 * s
        e = x['x2c'] - alpha1
        expected = a ** n_sub * x['xi1'] + s * e * (1.0 - a ** n_sub) / (1.0 - a)
        np.testing.assert_allclose(c.xi1, expected, rtol=1e-11, atol=1e-14)


@pytest.mark.parametrize('leakage', ['gamma', 'identity'])
@pytest.mark.parametrize('rho', [1.0, 0.0])
def test_exact_adaptation_equals_fine_euler(model, rho, leakage):
    """
    Match the exact adaptation update over a period with fine-step Euler, Y and v2 held.

    theta^' = -Gamma (Y^T v2 + 2 rho theta^) (leakage "gamma", the default) or
    -Gamma Y^T v2 - 2 rho theta^ ("identity").

    A long period (0.5 s) and a full, non-diagonal SPD Gamma make the test sensitive to the
    placement of Gamma, to exp(-2 rho Gamma h) versus its transpose or its diagonal, and to the
    rho = 0 limit.
    """
    rng = np.random.default_rng(21)
    L = rng.normal(size=(3, 3))
    gain = L @ L.T + 0.5 * np.eye(3)         # SPD, strongly non-diagonal
    assert np.abs(gain - np.diag(np.diag(gain))).max() > 0.3
    h = 0.5
    c = make(model, gain=gain, period=h, substeps=1000, rho=rho, k1=1.0, kappa1=1.0, phi1=0.0,
             leakage=leakage)
    x = random_inputs(rng)
    theta0 = x['theta_hat'].copy()
    c.theta_hat = theta0.copy()
    alpha1 = c.virtual_control(x['q'], x['xd'], x['xd_dot'])
    c.step(x['q'], x['qd'], alpha1, x['x2c'], x['x2c_dot'])
    Y = two_link_regressor(x['q'], x['qd'], x['x2c'], x['x2c_dot'])
    u = Y.T @ (x['qd'] - x['x2c'])

    def euler(steps):
        theta, dt = theta0.copy(), h / steps
        for _ in range(steps):
            leak = 2 * rho * (gain @ theta if leakage == 'gamma' else theta)
            theta = theta - dt * (gain @ u + leak)
        return theta

    coarse, fine = euler(20000), euler(40000)
    extrapolated = 2 * fine - coarse          # Richardson: removes Euler's O(dt) error
    scale = np.abs(theta0 - extrapolated).max()
    assert scale > 0.1                        # the estimate moved noticeably over the period
    np.testing.assert_allclose(c.theta_hat, extrapolated, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(c.theta_hat, fine, rtol=0, atol=1e-3 * scale)
    if rho == 0.0:
        # Constant right-hand side: theta^+ = theta^ - h Gamma Y^T v2 exactly.
        np.testing.assert_allclose(c.theta_hat, theta0 - h * gain @ u, rtol=1e-12, atol=1e-12)


def test_unknown_leakage_is_refused(model):
    with pytest.raises(ValueError, match='leakage must be one of'):
        make(model, leakage='Gamma^-1')


def test_compensation_converges_in_finite_time(model):
    """
    (19) with zero filter error: xi1' = -k1 xi1 - kappa1 sig^gamma(xi1) reaches 0 in finite time.

    With z = |xi1|^(1 - gamma): z' = -(1 - gamma)(k1 z + kappa1), so xi1 = 0 at
        T = ln(1 + k1 |xi1(0)|^(1 - gamma) / kappa1) / ((1 - gamma) k1),
    0.173 s for k1 = kappa1 = 10, gamma = 3/5, xi1(0) = 1, while the k1 rate alone (e^(-k1 t))
    needs ln(1e6)/k1 = 1.38 s to reach 1e-6.
    """
    k1, kappa1, g = 10.0, 10.0, 3 / 5
    h = 1e-3
    c = make(model, k1=k1, kappa1=kappa1, period=h, substeps=10)
    xi0 = np.array([1.0, -0.4])
    c.xi1 = xi0.copy()
    q = qd = x2c = x2c_dot = np.zeros(2)
    history = [c.xi1.copy()]
    for _ in range(1500):
        c.step(q, qd, x2c, x2c, x2c_dot)     # alpha1 = x2c: zero filter error
        history.append(c.xi1.copy())
    history = np.array(history)
    t = np.arange(len(history)) * h
    z0 = np.abs(xi0) ** (1 - g)
    T = np.log(1 + k1 * z0 / kappa1) / ((1 - g) * k1)
    np.testing.assert_allclose(T[0], math.log(2) / 4, rtol=1e-12)
    for j in range(2):
        tiny = np.abs(history[:, j]) < 1e-6
        reach = t[np.argmax(tiny)]
        assert tiny.any() and np.all(tiny[t >= reach])       # reaches 1e-6 and stays there
        assert 0.9 * T[j] < reach <= 1.05 * T[j]              # at about the finite-time bound
        assert reach < 0.2 * math.log(np.abs(xi0[j]) / 1e-6) / k1   # far faster than e^(-k1 t)
        # Before T the discrete solution follows the closed form to Euler accuracy.
        before = t < 0.8 * T[j]
        z = (z0[j] + kappa1 / k1) * np.exp(-(1 - g) * k1 * t[before]) - kappa1 / k1
        exact = np.sign(xi0[j]) * z ** (1 / (1 - g))
        np.testing.assert_allclose(history[before, j], exact, rtol=0, atol=2e-3 * abs(xi0[j]))

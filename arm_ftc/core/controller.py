"""
The adaptive finite-time command-filtered backstepping controller, (14) and (16)-(19).

One control period has two halves because the command filter sits between them:

    alpha1 = virtual_control(q, xd, xd')                       (16, first line)
    x2c, x2c' = command filter(alpha1)                         (15, another block)
    tau    = step(q, q', alpha1, x2c, x2c')                    (16, second line)

`step` also advances the controller's own states over the period: the compensation xi1 (19) and
the estimate theta^ (17). The traditional command-filtered baseline of the paper is this class
with phi1 = phi2 = kappa1 = 0.
"""
from fractions import Fraction
from math import copysign

from arm_ftc.core.compiled import elementwise, floats
import numpy as np


class BacksteppingController:
    def __init__(self, model, *, k1, k2, phi1, phi2, kappa1, gamma, adaptation_gain, rho,
                 initial_estimate, period, substeps=10, leakage='gamma'):
        """
        Set the gains, the initial estimate theta^(0) and the discretisation of (17) and (19).

        gamma is the pair of odd integers (g1, g2) of the exponent g1/g2 in (1/2, 1).
        adaptation_gain is Gamma, p x p symmetric positive definite (p = model.p). leakage says
        where Gamma acts in (17), which the paper's extracted text lost:

            "gamma"     theta^' = -Gamma (Y^T v2 + 2 rho theta^)   (default)
            "identity"  theta^' = -Gamma Y^T v2 - 2 rho theta^

        The proof decides it: with V containing theta~^T Gamma^-1 theta~ / 2, only the first
        gives the term 2 rho sum(theta~_s theta^_s) of (32). The two differ unless Gamma = I; in
        the examples (Gamma = 0.1 I) "identity" leaks ten times faster. It is offered because the
        extracted "-2 rho theta^ - Y^T v2" reads naturally that way, and because it reproduces
        the Example 2 baseline figures of the project's issue (test/test_closed_loop.py).
        """
        if leakage not in LEAKAGES:
            raise ValueError(f'leakage must be one of {LEAKAGES}, got {leakage!r}')
        self.model = model
        # Each gain one number for every joint, or one per joint.
        self.k1, self.k2 = _gain(k1, model.n), _gain(k2, model.n)
        self.phi1, self.phi2 = _gain(phi1, model.n), _gain(phi2, model.n)
        self.kappa1 = _gain(kappa1, model.n)
        self.gamma = float(Fraction(int(gamma[0]), int(gamma[1])))
        self.rho = float(rho)
        self.period = float(period)
        self.substeps = int(substeps)
        self._substep = self.period / self.substeps  # the Euler step of (19)
        gain = np.asarray(adaptation_gain, dtype=float)
        self.leakage = leakage
        self.estimate_transition, self.estimate_input = _exact_adaptation_update(
            gain, self.rho, self.period, leakage)
        # A diagonal Gamma (the examples') makes A and B diagonal: their diagonals then do the
        # update with the same products, the off-diagonal terms being exact zeros.
        self._diagonal_update = None
        if all(np.array_equal(m, np.diag(np.diag(m)))
               for m in (self.estimate_transition, self.estimate_input)):
            self._diagonal_update = (np.diag(self.estimate_transition).copy(),
                                     np.diag(self.estimate_input).copy())
        self.theta_hat = np.array(initial_estimate, dtype=float)
        self.xi1 = np.zeros(model.n)
        # The gains as the kernels read them (arrays of one or n elements, core.compiled).
        self._virtual_gains = _arrays(self.k1, self.phi1, self.gamma)
        self._law_gains = _arrays(self.k2, self.phi2, self.k1, self.kappa1, self.gamma)
        # Diagnostics of the last step, for the /controller/state topic.
        self.x1_tilde = np.zeros(model.n)
        self.v1 = np.zeros(model.n)
        self.v2 = np.zeros(model.n)

    def virtual_control(self, q, xd, xd_dot):
        """alpha1 = -k1 x1~ + xd' - phi1 sig^gamma(v1), with v1 = x1~ - xi1 (14), (16), (18)."""
        q = floats(q)
        shape = q.shape
        alpha1, x1_tilde, v1 = np.empty(shape), np.empty(shape), np.empty(shape)
        k1, phi1, gamma = self._virtual_gains
        _virtual_control(q, xd, xd_dot, self.xi1, k1, phi1, gamma, alpha1, x1_tilde, v1)
        self.x1_tilde, self.v1 = x1_tilde, v1
        return alpha1

    def step(self, q, qd, alpha1, x2c, x2c_dot):
        """
        Return tau = -k2 x2~ - phi2 sig^gamma(v2) + Y(q, q', x2c, x2c') theta^ (16).

        Then advance xi1 (19) and theta^ (17) over the period. Call after virtual_control for the
        same sample, with the command filter's answer to it. xi1, theta^, tau and the
        diagnostics are new arrays each step: a reader of the last ones keeps them.

        Compensation (19), xi1' = -k1 xi1 + (x2c - alpha1) - kappa1 sig^gamma(xi1) with the
        filter error held, runs by forward Euler in substeps: the finite-time term's slope is
        unbounded at xi1 = 0, so a single Euler step of a whole period would leave a limit cycle
        of amplitude about (kappa1 h)^(1/(1 - gamma)); with substeps of h/N it shrinks by
        N^(1/(1 - gamma)).
        """
        regressor = self.model.regressor(q, qd, x2c, x2c_dot)
        qd = floats(qd)
        shape, theta_hat = qd.shape, self.theta_hat
        tau, v2, xi1 = np.empty(shape), np.empty(shape), np.empty(shape)
        k2, phi2, k1, kappa1, gamma = self._law_gains
        _torque_and_compensation(qd, x2c, _matvec(regressor, theta_hat), alpha1, self.xi1, k2,
                                 phi2, k1, kappa1, gamma, self._substep, self.substeps, tau, v2,
                                 xi1)  # v2 = x2~ = q' - x2c (18)
        self.xi1, self.v2 = xi1, v2
        correlation = _matvec_transposed(regressor, v2)  # Y^T v2
        diagonal = self._diagonal_update
        if diagonal is None:
            self.theta_hat = (_matvec(self.estimate_transition, theta_hat)
                              + _matvec(self.estimate_input, correlation))
        else:
            updated = np.empty(theta_hat.shape)
            _diagonal_update(diagonal[0], diagonal[1], theta_hat, correlation, updated)
            self.theta_hat = updated
        return tau


def _arrays(*gains):
    """Return each gain as a kernel reads it, modulo its size: one element, or one per joint."""
    return tuple(np.array(g, dtype=float).ravel() if np.ndim(g) else np.array([g], dtype=float)
                 for g in gains)


def _gain(value, n):
    """Return a gain as a float (one for every joint) or an array of n (one per joint)."""
    if np.ndim(value) == 0:
        return float(value)
    array = np.array(value, dtype=float).ravel()
    if array.shape != (n,):
        raise ValueError(f'a gain must be one number or {n} (one per joint), got {array.size}')
    return array


# The kernels of (16) and (19), elementwise (core.compiled): xi1, x1~, v1, v2 and tau have the
# shape of q, e.g. (n,) or (runs, n); every other array is read modulo its size.
@elementwise
def _virtual_control(q, xd, xd_dot, xi1, k1, phi1, gamma, alpha1, x1_tilde, v1):
    """alpha1 = -k1 x1~ + xd' - phi1 sig^gamma(v1), x1~ = q - xd, v1 = x1~ - xi1."""
    for i in range(q.size):
        e = q.flat[i] - xd.flat[i % xd.size]
        v = e - xi1.flat[i % xi1.size]
        g = gamma.flat[i % gamma.size]
        x1_tilde.flat[i], v1.flat[i] = e, v
        alpha1.flat[i] = (-k1.flat[i % k1.size] * e + xd_dot.flat[i % xd_dot.size]
                          - phi1.flat[i % phi1.size] * copysign(abs(v) ** g, v))


@elementwise
def _torque_and_compensation(qd, x2c, y_theta, alpha1, xi1, k2, phi2, k1, kappa1, gamma, h,
                             substeps, tau, v2, xi1_out):
    """
    Torque (16) and compensation (19) elementwise: tau, v2 and xi1 after `substeps` Euler steps.

    tau = -k2 x2~ - phi2 sig^gamma(v2) + Y theta^ with v2 = x2~ = q' - x2c; xi1 is advanced by
    steps of h with the error x2c - alpha1 held, from xi1 into xi1_out.
    """
    for i in range(qd.size):
        c = x2c.flat[i % x2c.size]
        g = gamma.flat[i % gamma.size]
        v = qd.flat[i] - c
        v2.flat[i] = v
        tau.flat[i] = (-k2.flat[i % k2.size] * v - phi2.flat[i % phi2.size]
                       * copysign(abs(v) ** g, v) + y_theta.flat[i % y_theta.size])
        error = c - alpha1.flat[i % alpha1.size]
        k, kappa = k1.flat[i % k1.size], kappa1.flat[i % kappa1.size]
        x = xi1.flat[i % xi1.size]
        for _ in range(substeps):
            x += h * (-k * x + error - kappa * copysign(abs(x) ** g, x))
        xi1_out.flat[i] = x


@elementwise
def _diagonal_update(a, b, theta_hat, correlation, out):
    """(17) with diagonal A and B: theta^_k+1 = a theta^_k + b (Y^T v2), elementwise."""
    for i in range(out.size):
        out.flat[i] = (a.flat[i % a.size] * theta_hat.flat[i]
                       + b.flat[i % b.size] * correlation.flat[i])


def _matvec(matrix, vector):
    """
    Return matrix @ vector, or over leading axes: (..., m, k) and (..., k) -> (..., m).

    ndarray.dot for one matrix: np.dot's BLAS call (the same C function behind both), without
    the gufunc's overhead of @ or np.dot's dispatch.
    """
    if matrix.ndim == 2 and vector.ndim == 1:
        return matrix.dot(vector)
    return np.matmul(matrix, vector[..., None])[..., 0]


def _matvec_transposed(matrix, vector):
    """Return matrix^T @ vector, or over leading axes: (..., m, k) and (..., m) -> (..., k)."""
    if matrix.ndim == 2 and vector.ndim == 1:
        return vector.dot(matrix)
    return np.matmul(np.swapaxes(matrix, -1, -2), vector[..., None])[..., 0]


LEAKAGES = ('gamma', 'identity')


def _exact_adaptation_update(gain, rho, period, leakage='gamma'):
    """
    Zero-order-hold discretisation of (17), exact for Y and v2 held over the period.

    theta^' = -L theta^ - Gamma Y^T v2, with L = 2 rho Gamma ("gamma") or 2 rho I ("identity"),
    is linear in theta^ with constant input, so
        theta^_{k+1} = A theta^_k + B (Y^T v2),  A = exp(-L h),
        B = -(integral_0^h exp(-L s) ds) Gamma.
    L and Gamma share eigenvectors (Gamma is symmetric positive definite), so both follow from
    Gamma's eigendecomposition, and the rho = 0 limit (B = -h Gamma) is taken per eigenvalue.
    """
    eigenvalues, vectors = np.linalg.eigh(gain)
    decay = 2.0 * rho * (eigenvalues if leakage == 'gamma' else np.ones_like(eigenvalues))
    transition = np.exp(-decay * period)
    with np.errstate(divide='ignore', invalid='ignore'):
        integral = np.where(decay > 0.0,
                            (1.0 - transition) / np.where(decay > 0, decay, 1.0), period)
    a = (vectors * transition) @ vectors.T
    b = -(vectors * (integral * eigenvalues)) @ vectors.T
    return a, b


class SaturatingController(BacksteppingController):
    """
    The controller of (16)-(19) with an effort limit it knows, and anti-windup.

    The paper's controller assumes its tau is applied. A saturating drive (plant.effort_limit)
    breaks that, and the plant cannot tell the controller, so then the adaptive law (17) keeps
    integrating on the tracking error that its unapplied torque leaves (windup): theta^ drifts
    away to explain an error the parameters did not cause. Given the limit
    (controller.effort_limit), this controller clips its own tau to [-limit, limit] and, on every
    step where it clipped any joint, holds theta^ where it was (theta^_k+1 = theta^_k, leakage
    included): conditional integration, the simplest standard anti-windup. Everything else --
    alpha1, the compensation xi1 (19), which answers the command filter's error and not the
    saturation -- is unchanged, and saturation then shows up only as tracking error.
    `saturated` holds the joints clipped in the last step.

    It is off by default because it is a trade, not a fix (test/test_safety.py checks both
    sides). In Example 1 under a drive limit that its start-up transient hits, it keeps theta^
    near theta^(0) and the loop tracking where without it the torque can run away; but with
    theta^ learning less, the steady error is larger. In Example 2 the start-up saturation is
    where the paper's controller adapts theta^ away from theta/2; frozen there, the loop loses
    the reference. The leakage rho of (17) already bounds the windup; the anti-windup helps where
    the error during saturation is not the parameters' fault.
    """

    def __init__(self, model, *, effort_limit, **gains):
        super().__init__(model, **gains)
        self.effort_limit = np.array(effort_limit, dtype=float)
        self.saturated = np.zeros(model.n, dtype=bool)

    def step(self, q, qd, alpha1, x2c, x2c_dot):
        theta_hat = self.theta_hat
        tau = super().step(q, qd, alpha1, x2c, x2c_dot)
        limited = np.minimum(np.maximum(tau, -self.effort_limit), self.effort_limit)
        self.saturated = limited != tau
        if self.saturated.any():
            self.theta_hat = theta_hat  # step() rebinds theta_hat, so this is the value before it
        return limited

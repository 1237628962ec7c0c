"""
The command filter (15): Levant's first-order finite-time sliding-mode differentiator.

Per joint, with input alpha (the virtual control alpha1) and gains r1, r2 > 0:

    phi1' = l1
    l1    = -r1 sig^(1/2)(phi1 - alpha) + phi2
    phi2' = -r2 sign(phi2 - l1)

Outputs: x2c = phi1 and x2c' = l1. Levant (1998, "Robust exact differentiation via sliding mode
technique", Automatica 34(3)) shows exact differentiation after a finite time when |alpha''| <= C,
r2 > C and r1^2 >= 4 C (r2 + C) / (r2 - C); under input noise of amplitude eps the errors are
O(eps) on x2c and O(eps^(1/2)) on x2c' (the paper's Lemma 4).

The filter runs inside a digital controller of period h: alpha is held over each period (zero-order
hold) and the ODE is integrated in `substeps` equal substeps s = h / substeps, either by forward
Euler ("explicit") or by the implicit Euler scheme below ("implicit"), which does not chatter.
The held input is a staircase, an input perturbation of size ~|alpha'| h, which bounds the
accuracy at the sampling instants: x2c to O(|alpha'| h) and x2c' (read right after the jump of the
staircase) to about r1 (|alpha'| h / 2)^(1/2), i.e. O(h^(1/2)), for either scheme with substeps > 1
(for the implicit scheme with one substep, r1 (|alpha'| h)^(1/2) on a ramp).

Implicit (backward) Euler, after Acary & Brogliato (2010, "Implicit Euler numerical scheme and
chattering-free implementation of sliding mode systems", Systems & Control Letters 59) and its
application to differentiators by Mojallizadeh, Brogliato & Acary (2021, "Time-discretizations
of differentiators: design of implicit algorithms and comparative analysis", Int. J. Robust
Nonlinear Control). One substep, step s, held input a, Sgn the set-valued sign (Sgn(0) = [-1, 1]):

    phi1+ = phi1 + s l1+,   l1+ = -r1 sig^(1/2)(e+) + phi2+,
    phi2+ in phi2 - s r2 Sgn(phi2+ - l1+)

with e+ = phi1+ - a. Since phi2+ - l1+ = r1 sig^(1/2)(e+) and r1 > 0, Sgn(phi2+ - l1+) = Sgn(e+).
Substituting phi2+ into phi1+ - a = (phi1 - a) + s l1+ gives, with w = phi1 - a + s phi2,

    e+ + s r1 sig^(1/2)(e+) + s^2 r2 Sgn(e+)  contains  w.

The left side is a maximal monotone (strictly increasing) map of e+, so the solution is unique:
  * |w| <= s^2 r2: e+ = 0, the selection of Sgn is w / (s^2 r2), hence phi2+ = phi2 - w / s;
  * otherwise e+ has the sign of w and x = |e+|^(1/2) is the positive root of
    x^2 + s r1 x - (|w| - s^2 r2) = 0, i.e. x = 2c / (s r1 + sqrt(s^2 r1^2 + 4c)) with
    c = |w| - s^2 r2 > 0 (the form without cancellation); phi2+ = phi2 - s r2 sign(w).
Then phi1+ = a + e+. Both cases in one branch-free expression, with v = w / s:

    t = max(|v| - s r2, 0),  c = s t,  phi2+ = sign(v) t - (phi1 - a) / s,  e+ = sign(v) x^2,

since the first case has t = 0 (x = 0) and the second has

    phi2 - s r2 sign(w) = sign(v) t - (v - phi2).

With alpha constant the filter reaches e = 0, phi2 = 0 exactly: x2c = alpha and x2c' = 0.
"""
from math import copysign, sqrt

from arm_ftc.core.compiled import elementwise, floats, inline
import numpy as np

DISCRETISATIONS = ('explicit', 'implicit')
# Which input x2c' = l1 is evaluated with at t_k, where the held input jumps from alpha_{k-1} to
# alpha_k: "new_input" (alpha_k, the right limit) or "held_input" (alpha_{k-1}, the left limit:
# the derivative the filter had at the end of the last period).
X2C_DOT_SAMPLES = ('new_input', 'held_input')


def _positive_gain(name, value):
    arr = np.array(value, dtype=float)
    if arr.ndim > 1:
        raise ValueError(
            f'{name} must be a scalar or a 1-D per-joint array, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0.0):
        raise ValueError(f'{name} must be finite and > 0 for every joint, got {value!r}')
    return arr


class CommandFilter:
    """
    Levant's differentiator (15) for n joints, held input over each control period.

    CommandFilter(r1, r2, period, substeps, discretisation="explicit", n=None,
                  x2c_dot_sample="new_input")

    r1, r2: per-joint gains (scalars are broadcast to n; n is taken from the arrays when not
    given). period: the control period h > 0. substeps: integer >= 1, the number of equal substeps
    per period. discretisation: "explicit" (forward Euler) or "implicit" (chattering-free, see the
    module docstring). x2c_dot_sample: one of X2C_DOT_SAMPLES. The state (phi1, phi2) starts at
    zero; set it with `reset`.

    Contract, at control step k: `step(alpha_k)` returns (x2c, x2c') computed from the state at
    t_k and alpha_k, then advances the state to t_{k+1} with alpha_k held.
    """

    def __init__(self, r1, r2, period, substeps, discretisation='explicit', n=None,
                 x2c_dot_sample='new_input'):
        if discretisation not in DISCRETISATIONS:
            raise ValueError(
                f'unknown discretisation {discretisation!r}; use one of {DISCRETISATIONS}')
        if x2c_dot_sample not in X2C_DOT_SAMPLES:
            raise ValueError(
                f'unknown x2c_dot_sample {x2c_dot_sample!r}; use one of {X2C_DOT_SAMPLES}')
        r1 = _positive_gain('r1', r1)
        r2 = _positive_gain('r2', r2)
        try:
            period = float(period)
        except (TypeError, ValueError):
            raise ValueError(f'period must be a positive number, got {period!r}') from None
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
        if isinstance(substeps, (bool, np.bool_)) or not isinstance(substeps, (int, np.integer)) \
                or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        if n is None:
            sizes = {a.size for a in (r1, r2) if a.ndim == 1}
            if not sizes:
                raise ValueError('n is required when r1 and r2 are both scalars')
            if len(sizes) > 1:
                raise ValueError(f'r1 and r2 have different lengths {r1.shape}, {r2.shape}')
            n = sizes.pop()
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f'n must be an integer >= 1, got {n!r}')
        n = int(n)
        for name, arr in (('r1', r1), ('r2', r2)):
            if arr.ndim == 1 and arr.size != n:
                raise ValueError(f'{name} has {arr.size} entries but n = {n}')

        self._n = n
        self._r1 = np.broadcast_to(r1, (n,)).copy()
        self._r2 = np.broadcast_to(r2, (n,)).copy()
        self._period = period
        self._substeps = int(substeps)
        self._discretisation = discretisation
        s = period / self._substeps
        self._s = s
        # Constants of the substep loop.
        self._sr1 = s * self._r1
        self._sr2 = s * self._r2
        self._sr1_sq = self._sr1 ** 2
        self._phi1 = np.zeros(n)
        self._phi2 = np.zeros(n)
        self._x2c_dot_sample = x2c_dot_sample
        self._held = None  # the input held over the last period
        self._implicit = discretisation == 'implicit'

    # -- read-only configuration -------------------------------------------------------------
    n = property(lambda self: self._n)
    r1 = property(lambda self: self._r1.copy())
    r2 = property(lambda self: self._r2.copy())
    period = property(lambda self: self._period)
    substeps = property(lambda self: self._substeps)
    discretisation = property(lambda self: self._discretisation)
    x2c_dot_sample = property(lambda self: self._x2c_dot_sample)

    # -- state -------------------------------------------------------------------------------
    @property
    def phi1(self):
        return self._phi1.copy()

    @property
    def phi2(self):
        return self._phi2.copy()

    @property
    def state(self):
        """(phi1, phi2) as copies."""
        return self._phi1.copy(), self._phi2.copy()

    def reset(self, phi1, phi2=None):
        """Set phi1 (and phi2, default 0); scalars broadcast to n."""
        self._phi1[...] = self._vector(phi1, 'phi1')
        self._phi2[...] = 0.0 if phi2 is None else self._vector(phi2, 'phi2')
        self._held = None

    # -- filter ------------------------------------------------------------------------------
    def output(self, alpha):
        """Return (x2c, x2c') = (phi1, -r1 sig^(1/2)(phi1 - alpha) + phi2) at the current state."""
        return self.output_from((self._phi1, self._phi2), alpha)

    def output_from(self, state, alpha, held=None):
        """
        Return (x2c, x2c') at the filter state `state` = (phi1, phi2) with input alpha_k.

        x2c' is read as x2c_dot_sample says (`held`: the input of the last period, None at
        k = 0). This is the output map alone, for a node that gets the state from elsewhere
        (nodes/controller.py). It is the filter's direct feedthrough: x2c' = l1 depends on
        alpha_k itself, while the state at t_k depends only on inputs before it.
        """
        phi1, phi2 = state
        a = self._vector(alpha, 'alpha')
        if self._x2c_dot_sample == 'held_input' and held is not None:
            a = held
        x2c_dot = np.empty(phi2.shape)
        _output(phi1, phi2, a, self._r1, x2c_dot)
        return phi1.copy(), x2c_dot

    def step(self, alpha):
        """
        Return (x2c, x2c') at t_k, then advance the state over one period with alpha held.

        x2c' is l1 with alpha_k ("new_input") or with the input of the last period
        ("held_input"; at k = 0, which has none, with alpha_0). One compiled call does both.
        """
        a = floats(alpha)
        phi1, held = self._phi1, self._held
        if a.shape != phi1.shape:
            a = self._vector(a, 'alpha')
        shape = phi1.shape
        x2c, x2c_dot = np.empty(shape), np.empty(shape)
        _step(phi1, self._phi2, a, a if held is None else held, self._r1, self._s, self._sr1,
              self._sr2, self._sr1_sq, self._substeps, self._implicit, x2c, x2c_dot)
        if self._x2c_dot_sample == 'held_input':
            self._held = a.copy()
        return x2c, x2c_dot

    def _vector(self, x, name):
        x = floats(x)
        if x.shape != self._phi1.shape:
            try:
                # a writable copy: a read-only broadcast view is a new signature to the kernels
                x = np.broadcast_to(x, self._phi1.shape).copy()
            except ValueError:
                raise ValueError(
                    f'{name} must have shape {self._phi1.shape}, got {x.shape}') from None
        return x


@elementwise
def _output(phi1, phi2, alpha, r1, x2c_dot):
    """x2c' = l1 = -r1 sig^(1/2)(phi1 - alpha) + phi2, elementwise."""
    for i in range(x2c_dot.size):
        x2c_dot.flat[i] = _l1(phi1.flat[i % phi1.size], phi2.flat[i % phi2.size],
                              alpha.flat[i % alpha.size], r1.flat[i % r1.size])


@elementwise
def _step(phi1, phi2, alpha, sample, r1, s, sr1, sr2, sr1_sq, substeps, implicit, x2c,
          x2c_dot):
    """
    Write the output (x2c, x2c') at the state, x2c' with input `sample`; then advance the state.

    The state (phi1, phi2) is advanced in place, `substeps` steps of s with alpha held, by the
    implicit scheme or by forward Euler, each element on its own.
    """
    for i in range(phi1.size):
        a, r1s, r2s = alpha.flat[i % alpha.size], sr1.flat[i % sr1.size], sr2.flat[i % sr2.size]
        p1, p2 = phi1.flat[i], phi2.flat[i]
        x2c.flat[i] = p1
        x2c_dot.flat[i] = _l1(p1, p2, sample.flat[i % sample.size], r1.flat[i % r1.size])
        if implicit:
            p1, p2 = _implicit_substeps(p1, p2, a, s, r1s, r2s, sr1_sq.flat[i % sr1_sq.size],
                                        substeps)
        else:
            p1, p2 = _explicit_substeps(p1, p2, a, s, r1s, r2s, substeps)
        phi1.flat[i], phi2.flat[i] = p1, p2


# The equations, per element, inlined into the kernels above.
@inline
def _l1(p1, p2, a, r1):
    """l1 = -r1 sig^(1/2)(phi1 - alpha) + phi2, written as phi2 - r1 sig."""
    d = p1 - a
    return p2 - r1 * copysign(sqrt(abs(d)), d)


@inline
def _explicit_substeps(p1, p2, a, s, r1s, r2s, substeps):
    """Forward Euler of (15), `substeps` steps of s, alpha held; r1s = s r1, r2s = s r2."""
    for _ in range(substeps):
        d = p1 - a                                   # phi1 - alpha
        p1 += s * p2 - r1s * copysign(sqrt(abs(d)), d)  # phi1 + s l1
        # phi2 - l1 = r1 sig^(1/2)(d), so sign(phi2 - l1) = sign(d)
        if d > 0.0:
            p2 -= r2s
        elif d < 0.0:
            p2 += r2s
    return p1, p2


@inline
def _implicit_substeps(p1, p2, a, s, r1s, r2s, r1s_sq, substeps):
    """Step the implicit Euler scheme of the module docstring `substeps` times, alpha held."""
    for _ in range(substeps):
        d = (p1 - a) / s
        v = d + p2                                    # w / s
        t = abs(v) - r2s
        t = t if t > 0.0 else 0.0                     # c = s t
        p2 = copysign(t, v) - d                       # phi2+ (both cases)
        x = 2.0 * s * t / (r1s + sqrt(r1s_sq + 4.0 * s * t))  # |e+|^(1/2)
        p1 = a + copysign(x * x, v)                   # phi1+ = alpha + e+
    return p1, p2

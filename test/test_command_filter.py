"""
Tests of the command filter (15), Levant's differentiator, in its two discretisations.

Bounds of the sampled filter, used below (h the control period, c = max |alpha'|):
the controller holds alpha over each period, so the filter sees a staircase that differs from
alpha by up to c h. At the sampling instants this gives |x2c - alpha| = O(c h). For x2c' = l1 the
floor is larger, O(h^(1/2)): within a period phi2 barely moves (by <= r2 h), phi1 moves at the
mean rate alpha', so phi1 - alpha_k sweeps an interval of length ~c h around 0 and is ~ -c h / 2
right after the jump of the staircase, where the output is read; hence
|x2c' - alpha'| ~ r1 (c h / 2)^(1/2).
"""
from arm_ftc.core.command_filter import CommandFilter
import numpy as np
import pytest

H = 1e-3          # control period of the project
SUBSTEPS = 10


def f(t):
    return np.sin(t) + 0.5 * np.sin(2.3 * t)


def fd(t):
    return np.cos(t) + 1.15 * np.cos(2.3 * t)


F_DDOT_MAX = 1.0 + 0.5 * 2.3 ** 2       # Lipschitz constant C of f' (bound on |f''|)


def run(cf, alpha):
    """Drive a one-joint filter with the samples alpha[k]; return x2c[k], x2c'[k]."""
    x = np.empty(len(alpha))
    xd = np.empty(len(alpha))
    for k in range(len(alpha)):
        x2c, x2c_dot = cf.step(alpha[k:k + 1])
        x[k], xd[k] = x2c[0], x2c_dot[0]
    return x, xd


def levant_condition(r1, r2, C):
    """Levant (1998): r2 > C and r1^2 >= 4 C (r2 + C) / (r2 - C)."""
    return r2 > C and r1 ** 2 >= 4.0 * C * (r2 + C) / (r2 - C)


# -- 1. finite-time exact differentiation
# ----------------------------------------------------------

@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
@pytest.mark.parametrize('r', [30.0, 80.0])    # Example 1 and Example 2 gains
def test_finite_time_differentiation(discretisation, r):
    assert levant_condition(r, r, F_DDOT_MAX)
    t = np.arange(int(6.0 / H)) * H
    a = f(t)
    cf = CommandFilter(r, r, H, SUBSTEPS, discretisation, n=1)
    cf.reset(a[0] + 1.0)                          # a large initial error, phi2 = 0
    x, xd = run(cf, a)
    e0, e1 = np.abs(x - a), np.abs(xd - fd(t))

    steady = t >= 1.0
    c = np.abs(fd(t[steady])).max()
    bound0 = 1.5 * c * H                          # measured 0.65 .. 0.9 c h
    bound1 = 1.25 * r * np.sqrt(c * H / 2.0)      # measured 1.03 .. 1.11 times the estimate
    assert e0[steady].max() <= bound0
    assert e1[steady].max() <= bound1
    # The floor is really reached (the bounds are not loose by orders of magnitude).
    assert e1[steady].max() >= 0.5 * r * np.sqrt(c * H / 2.0)

    # Finite time: both errors enter their bands early and never leave them.
    settle0 = t[np.nonzero(e0 > bound0)[0].max()]
    settle1 = t[np.nonzero(e1 > bound1)[0].max()]
    assert settle0 < 0.2 and settle1 < 0.2
    # It converges: early errors (t = 10 ms, inside the transient) are far above the final ones.
    k = int(round(0.01 / H))
    assert e0[k] > 100.0 * e0[steady].max()
    assert e1[k] > 5.0 * e1[steady].max()


def test_explicit_errors_shrink_with_the_period():
    def steady_errors(h):
        t = np.arange(int(3.0 / h)) * h
        cf = CommandFilter(30.0, 30.0, h, SUBSTEPS, 'explicit', n=1)
        cf.reset(f(0.0))
        x, xd = run(cf, f(t))
        m = t >= 1.0
        return np.abs(x - f(t))[m].max(), np.abs(xd - fd(t))[m].max()

    e0, e1 = steady_errors(H)
    e0q, e1q = steady_errors(H / 4.0)
    assert e0q < 0.4 * e0          # O(h): ratio ~1/4
    assert e1q < 0.65 * e1         # O(h^(1/2)): ratio ~1/2


# -- 2. bounded noise: Lemma 4 / Levant (1998)
# ------------------------------------------------------

MU1 = 1.5          # |x2c - alpha0|  <= MU1 eps;            measured 0.5 .. 1.2
LAMBDA1_PER_R1 = 1.6   # |x2c' - alpha0'| <= 1.6 r1 eps^(1/2); measured 1.2 .. 1.42 r1


@pytest.mark.parametrize('discretisation,r',
                         [('explicit', 30.0), ('implicit', 30.0), ('implicit', 80.0)])
def test_noise_bounds_and_scaling(discretisation, r):
    t = np.arange(int(8.0 / H)) * H
    steady = t >= 2.0
    e1_max = []
    for eps in (0.01, 0.04, 0.16):
        rng = np.random.default_rng(12345)
        a = f(t) + rng.uniform(-eps, eps, t.size)
        cf = CommandFilter(r, r, H, SUBSTEPS, discretisation, n=1)
        cf.reset(a[0])
        x, xd = run(cf, a)
        e0 = np.abs(x - f(t))[steady].max()
        e1 = np.abs(xd - fd(t))[steady].max()
        assert e0 <= MU1 * eps
        assert e1 <= LAMBDA1_PER_R1 * r * np.sqrt(eps)
        assert e1 >= 0.8 * r * np.sqrt(eps)   # the noise, not the sampling, sets this error
        e1_max.append(e1)
    # eps x4 -> derivative error x sqrt(4) = 2.
    ratios = np.array(e1_max[1:]) / np.array(e1_max[:-1])
    assert np.all((ratios > 1.6) & (ratios < 2.4)), ratios


# -- 3. chattering
# ----------------------------------------------------------------------------------

def test_constant_input_implicit_is_exact_explicit_chatters():
    alpha = np.array([0.2])
    res = {}
    for disc in ('explicit', 'implicit'):
        cf = CommandFilter(30.0, 30.0, H, SUBSTEPS, disc, n=1)
        cf.reset(0.7, 0.3)
        out = [cf.step(alpha) for _ in range(2000)]
        res[disc] = (np.array([o[0][0] for o in out[1000:]]),
                     np.array([o[1][0] for o in out[1000:]]))
    x, xd = res['implicit']
    assert np.all(x == 0.2)
    assert np.abs(xd).max() < 1e-12
    x, xd = res['explicit']
    s = H / SUBSTEPS
    assert np.abs(xd).max() > 1e-6                 # measured 4e-2: a limit cycle ...
    assert np.abs(xd).max() < 10.0 * 30.0 * np.sqrt(30.0) * s   # ... of order r1 (r2)^(1/2) s


def test_ramp_input_implicit_does_not_chatter():
    # Compare at the same integration step s: one substep per call, so every Euler step is seen.
    s, c = 1e-4, 0.7
    k = np.arange(20000)
    a = c * k * s
    res = {}
    for disc in ('explicit', 'implicit'):
        cf = CommandFilter(30.0, 30.0, s, 1, disc, n=1)
        x, xd = run(cf, a)
        res[disc] = (x[10000:] - a[10000:], xd[10000:])
    lag, xd = res['implicit']
    # Derived steady state of the implicit scheme: phi1_k = alpha_{k-1} exactly, phi2 = c, so the
    # output at (state_k, alpha_k) is x2c = alpha_k - c s and x2c' = c + r1 (c s)^(1/2).
    np.testing.assert_allclose(lag, -c * s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xd, c + 30.0 * np.sqrt(c * s), rtol=0, atol=1e-9)
    assert np.ptp(xd) < 1e-9
    lag, xd = res['explicit']
    assert np.ptp(xd) > 1e-2                       # explicit Euler keeps chattering


# -- 4. contract, agreement, vectorisation, implicit solution
# ---------------------------------------

@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
def test_output_is_pure_and_step_returns_pre_step_output(discretisation):
    cf = CommandFilter([30.0, 80.0], [30.0, 80.0], H, SUBSTEPS, discretisation)
    cf.reset([0.3, -0.2], [0.1, 0.5])
    alpha = np.array([0.5, 0.1])
    before = cf.state
    o1 = cf.output(alpha)
    o2 = cf.output(alpha)
    after = cf.state
    for b, a_ in zip(before, after):
        np.testing.assert_array_equal(b, a_)
    for u, v in zip(o1, o2):
        np.testing.assert_array_equal(u, v)
    np.testing.assert_array_equal(o1[0], before[0])
    gap = before[0] - alpha
    np.testing.assert_allclose(o1[1], before[1] - np.array([30.0, 80.0]) * np.sign(gap)
                               * np.sqrt(np.abs(gap)))
    o1[0][:] = 99.0                                # returned arrays are not the state
    np.testing.assert_array_equal(cf.phi1, before[0])

    stepped = cf.step(alpha)
    for u, v in zip(stepped, o2):
        np.testing.assert_array_equal(u, v)
    assert not np.array_equal(cf.phi1, before[0])  # the state moved to t_{k+1}

    cf.reset([1.0, 2.0])
    np.testing.assert_array_equal(cf.phi2, [0.0, 0.0])


@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
def test_held_input_sample_reads_x2c_dot_with_the_last_periods_input(discretisation):
    """
    Read x2c' at t_k as l1 with alpha_{k-1} (alpha_0 at k = 0) with x2c_dot_sample="held_input".

    The state, and so x2c, evolve exactly as with the default "new_input".
    """
    new = CommandFilter([30.0, 80.0], [30.0, 80.0], H, SUBSTEPS, discretisation)
    held = CommandFilter([30.0, 80.0], [30.0, 80.0], H, SUBSTEPS,
                         discretisation, x2c_dot_sample='held_input')
    assert held.x2c_dot_sample == 'held_input' and new.x2c_dot_sample == 'new_input'
    rng = np.random.default_rng(5)
    previous = None
    for k in range(40):
        alpha = rng.uniform(-1, 1, 2)
        expected = held.output(alpha if previous is None else previous)
        x2c_new, dot_new = new.step(alpha)
        x2c_held, dot_held = held.step(alpha)
        np.testing.assert_array_equal(x2c_held, x2c_new)
        np.testing.assert_array_equal(dot_held, expected[1])
        if k == 0:
            np.testing.assert_array_equal(dot_held, dot_new)
        else:
            assert not np.array_equal(dot_held, dot_new)
        previous = alpha
    held.reset([0.0, 0.0])  # a reset forgets the held input: the next step reads alpha_0 again
    alpha = np.array([0.4, -0.4])
    np.testing.assert_array_equal(held.step(alpha)[1], CommandFilter(
        [30.0, 80.0], [30.0, 80.0], H, SUBSTEPS, discretisation).step(alpha)[1])


def test_explicit_and_implicit_agree_at_small_step():
    def diff(substeps):
        t = np.arange(int(0.3 / H)) * H
        a = f(t)
        out = {}
        for disc in ('explicit', 'implicit'):
            cf = CommandFilter(30.0, 30.0, H, substeps, disc, n=1)
            cf.reset(a[0] + 1.0)
            out[disc] = run(cf, a)
        return [np.abs(u - v).max() for u, v in zip(out['explicit'], out['implicit'])]

    d0, d1 = diff(100)                             # s = 1e-5 s, through a transient of size 1
    assert d0 < 3e-4 and d1 < 0.2
    d0c, d1c = diff(10)
    assert d0 < 0.2 * d0c and d1 < 0.2 * d1c      # the difference is the discretisation's


@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
def test_joints_are_independent(discretisation):
    r1, r2 = np.array([30.0, 80.0]), np.array([20.0, 120.0])
    t = np.arange(500) * H
    alpha = np.stack([f(t), 2.0 * np.cos(1.7 * t)], axis=1)
    both = CommandFilter(r1, r2, H, SUBSTEPS, discretisation)
    both.reset([0.5, -0.5], [0.1, 0.0])
    single = [CommandFilter(r1[j], r2[j], H, SUBSTEPS, discretisation, n=1) for j in range(2)]
    single[0].reset(0.5, 0.1)
    single[1].reset(-0.5, 0.0)
    for k in range(len(t)):
        x, xd = both.step(alpha[k])
        for j in range(2):
            xj, xdj = single[j].step(alpha[k, j:j + 1])
            assert x[j] == pytest.approx(xj[0], abs=1e-14)
            assert xd[j] == pytest.approx(xdj[0], abs=1e-14)


def test_implicit_step_solves_the_backward_euler_inclusion():
    rng = np.random.default_rng(7)
    n, s = 2000, 1e-3
    r1, r2 = rng.uniform(1.0, 100.0, n), rng.uniform(1.0, 100.0, n)
    phi1, phi2, a = rng.normal(0, 5e-5, n), rng.normal(0, 0.03, n), rng.normal(0, 5e-5, n)
    cf = CommandFilter(r1, r2, s, 1, 'implicit')
    cf.reset(phi1, phi2)
    cf.step(a)
    p1, p2 = cf.state
    e = p1 - a
    l1 = -r1 * np.sign(e) * np.sqrt(np.abs(e)) + p2
    np.testing.assert_allclose(p1, phi1 + s * l1, rtol=0, atol=1e-15)
    sgn = (phi2 - p2) / (s * r2)                   # the selection of Sgn(e+)
    assert np.all(np.abs(sgn) <= 1.0 + 1e-9)
    moving = e != 0.0
    np.testing.assert_allclose(sgn[moving], np.sign(e[moving]), rtol=0, atol=1e-9)
    assert 200 < np.count_nonzero(moving) < n - 200  # both cases exercised


# -- 5. bad arguments
# -------------------------------------------------------------------------------

@pytest.mark.parametrize('kwargs', [
    {'discretisation': 'rk4'},
    {'r1': 0.0},
    {'r1': [30.0, -1.0]},
    {'r2': -30.0},
    {'r2': [30.0, np.nan]},
    {'r1': [[30.0, 30.0]]},
    {'period': 0.0},
    {'period': -1e-3},
    {'period': np.inf},
    {'substeps': 0},
    {'substeps': 2.5},
    {'substeps': True},
    {'n': 3},
    {'r1': 30.0, 'r2': 30.0, 'n': None},
    {'r1': [30.0, 30.0, 30.0], 'n': None},
    {'x2c_dot_sample': 'midpoint'},
])
def test_bad_arguments(kwargs):
    args = {'r1': [30.0, 30.0], 'r2': [30.0, 30.0], 'period': H, 'substeps': SUBSTEPS,
            'discretisation': 'explicit', 'n': None}
    args.update(kwargs)
    with pytest.raises(ValueError):
        CommandFilter(**args)


def test_bad_shapes():
    cf = CommandFilter(30.0, 30.0, H, SUBSTEPS, n=2)
    with pytest.raises(ValueError):
        cf.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        cf.output(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        cf.reset([1.0, 2.0, 3.0])
    cf.step(0.5)                                   # a scalar input is broadcast to the joints


@pytest.mark.parametrize('sample', ['new_input', 'held_input'])
def test_the_output_map_alone_gives_the_filters_output_from_its_state(sample):
    """
    Return from output_from exactly what step(alpha_k) returns, as the controller node needs.

    The controller has the state at t_k (sent by the filter node once it had alpha_k-1) and
    alpha_k.
    """
    def make():
        return CommandFilter([30.0, 80.0], [25.0, 60.0], H, SUBSTEPS, 'implicit',
                             x2c_dot_sample=sample)

    filter_, output_map = make(), make()
    rng = np.random.default_rng(11)
    previous = None
    for _ in range(50):
        alpha = rng.uniform(-1, 1, 2)
        state = filter_.state
        x2c, x2c_dot = filter_.step(alpha)
        mapped = output_map.output_from(state, alpha, previous)
        np.testing.assert_array_equal(mapped[0], x2c)
        np.testing.assert_array_equal(mapped[1], x2c_dot)
        previous = alpha
    assert np.array_equal(output_map.phi1, np.zeros(2))  # the map never touches its own state

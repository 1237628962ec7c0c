"""
An independent, monolithic re-implementation of the discretised closed loop agrees with ours.

The blocks of arm_ftc.core are each tested against their equations; this checks how they are
chained. Written once as one plain loop on Python floats -- the way a control engineer would
code equations.md in a script -- with every discretisation choice of arm_ftc made explicitly:
reference at t_k; alpha1_k; filter output (phi1_k, l1 with alpha1_k) then 10 forward-Euler
substeps with alpha1_k held; tau_k; backlash play operator on tau_k; xi1 by 10 Euler substeps
with x2c - alpha1 held; theta^ by the exact zero-order-hold solution of (17); RK4 on the arm
under psi_k. Only the arm model (forward dynamics, regressor) is shared with the package.

The loops first differ in the last bit a few steps in, and the proposed controller amplifies
such differences over longer runs, so Example 1's proposed loop is compared over 2 s; the other
cases, which change a block or a discretisation choice that acts from the first step, over 1 s.
"""
import math
from pathlib import Path

from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_config
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def floats(values):
    return np.asarray(values, dtype=float).ravel().tolist()


def sig(x, power):
    return math.copysign(abs(x) ** power, x)


def monolithic(cfg, steps):
    """q_k for k < steps, by one straight loop over the equations (see the module docstring)."""
    model, h, n = cfg.model, cfg['control_period'], cfg.model.n
    k1, k2 = cfg['controller.k1'], cfg['controller.k2']
    phi1g, phi2g, kappa1 = cfg['controller.phi1'], cfg['controller.phi2'], cfg['controller.kappa1']
    gamma = cfg['controller.gamma_numerator'] / cfg['controller.gamma_denominator']
    gain = np.asarray(cfg['controller.adaptation_gain'], dtype=float)
    gain = np.diag(gain) if gain.ndim == 1 else gain
    assert np.count_nonzero(gain - np.diag(np.diag(gain))
                            ) == 0, 'the oracle takes a diagonal Gamma'
    rho = cfg['controller.rho']
    r1, r2 = floats(cfg['command_filter.r1']), floats(cfg['command_filter.r2'])
    slope, right, left = (floats(cfg[f'plant.backlash.{k}']) for k in ('slope', 'right', 'left'))
    amplitude, frequency, phase, offset = (floats(cfg[f'reference.{k}'])
                                           for k in ('amplitude', 'frequency', 'phase', 'offset'))
    fsub, xsub = cfg['command_filter.substeps'], cfg['controller.substeps']
    assert cfg['command_filter.discretisation'] == 'explicit' and cfg['plant.substeps'] == 1
    # theta^_{k+1} = A theta^_k - B Y^T v2: diagonal Gamma, so per parameter
    g_diag = np.diag(gain).tolist()
    a_exact = [math.exp(-2 * rho * g * h) for g in g_diag]
    b_exact = [(1 - a) / (2 * rho * g) if rho > 0 else h for a, g in zip(a_exact, g_diag)]

    q = floats(cfg['plant.initial_position'])
    qd = floats(cfg['plant.initial_velocity'])
    psi = floats(cfg['plant.backlash.initial_output'])
    theta = floats(cfg['controller.initial_estimate'])
    phi1, phi2, xi1 = [0.0] * n, [0.0] * n, [0.0] * n
    held = None  # alpha1 of the last period, for x2c_dot_sample: held_input
    period_ns = cfg.period_ns
    out = np.empty((steps, n))
    for k in range(steps):
        out[k] = q
        t = (k * period_ns) / 1e9
        w = frequency  # rad/s
        xd = [a * math.sin(wj * t + p) + o for a, wj, p, o in zip(amplitude, w, phase, offset)]
        xd_dot = [a * wj * math.cos(wj * t + p) for a, wj, p in zip(amplitude, w, phase)]
        e1 = [q[j] - xd[j] for j in range(n)]
        alpha = [-k1 * e1[j] + xd_dot[j] - phi1g * sig(e1[j] - xi1[j], gamma) for j in range(n)]
        x2c = list(phi1)
        new_input = cfg['command_filter.x2c_dot_sample'] == 'new_input'
        read = alpha if new_input or held is None else held
        x2c_dot = [phi2[j] - r1[j] * sig(phi1[j] - read[j], 0.5) for j in range(n)]
        held = alpha
        s = h / fsub
        for j in range(n):
            for _ in range(fsub):
                d = phi1[j] - alpha[j]
                phi1[j] += s * (phi2[j] - r1[j] * sig(d, 0.5))
                phi2[j] -= s * r2[j] * ((d > 0) - (d < 0))
        v2 = [qd[j] - x2c[j] for j in range(n)]
        regressor = model.regressor(np.array(q), np.array(qd), np.array(x2c), np.array(x2c_dot))
        y_theta = (regressor @ np.array(theta)).tolist()
        tau = [-k2 * v2[j] - phi2g * sig(v2[j], gamma) + y_theta[j] for j in range(n)]
        s = h / xsub
        for j in range(n):
            for _ in range(xsub):
                xi1[j] += s * (-k1 * xi1[j] + (x2c[j] - alpha[j]) - kappa1 * sig(xi1[j], gamma))
        y_v2 = (regressor.T @ np.array(v2)).tolist()
        theta = [a_exact[i] * theta[i] - b_exact[i] * g_diag[i] * y_v2[i]
                 for i in range(len(theta))]
        psi = [min(max(psi[j], slope[j] * (tau[j] - right[j])),
                   slope[j] * (tau[j] - left[j])) for j in range(n)]

        def f(x, v):
            return model.forward_dynamics(np.array(x), np.array(v), np.array(psi)).tolist()

        a1 = f(q, qd)
        q2 = [q[j] + h / 2 * qd[j] for j in range(n)]
        v2_ = [qd[j] + h / 2 * a1[j] for j in range(n)]
        a2 = f(q2, v2_)
        q3 = [q[j] + h / 2 * v2_[j] for j in range(n)]
        v3 = [qd[j] + h / 2 * a2[j] for j in range(n)]
        a3 = f(q3, v3)
        q4, v4 = [q[j] + h * v3[j] for j in range(n)], [qd[j] + h * a3[j] for j in range(n)]
        a4 = f(q4, v4)
        q = [q[j] + h / 6 * (qd[j] + 2 * v2_[j] + 2 * v3[j] + v4[j]) for j in range(n)]
        qd = [qd[j] + h / 6 * (a1[j] + 2 * a2[j] + 2 * a3[j] + a4[j]) for j in range(n)]
    return out


@pytest.mark.parametrize('name, sample, duration', [('example1_proposed', 'new_input', 2.0),
                                                    ('example1_baseline_case1', 'new_input', 1.0),
                                                    ('example2_proposed', 'new_input', 1.0),
                                                    ('example2_baseline_case3', 'new_input', 1.0),
                                                    ('example2_proposed', 'held_input', 1.0)])
def test_monolithic_loop_agrees_with_the_closed_loop(name, sample, duration):
    cfg = load_config(CONFIG / f'{name}.yaml',
                      {'duration': duration, 'command_filter.x2c_dot_sample': sample})
    ours = simulate(cfg)
    theirs = monolithic(cfg, cfg.steps)
    assert ours.stop_reason == ''
    np.testing.assert_allclose(ours['q'], theirs, rtol=0, atol=1e-11)

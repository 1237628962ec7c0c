"""
The compiled core: equal to c8ab612's numbers, to plain-Python equations, and batch-shaped.

test/data/core_c8ab612.json holds sampled rows of 2 s (2000 steps) of both examples, proposed
and baseline, from the core of c8ab612 (the last one with per-joint Python loops), written
with 17 significant digits.
"""
import json
from math import copysign, sqrt
from pathlib import Path
import subprocess
import sys

from arm_ftc.blocks import simulate
from arm_ftc.core import integrator
from arm_ftc.core.backlash import Backlash
from arm_ftc.core.command_filter import _step, CommandFilter
from arm_ftc.core.controller import _torque_and_compensation, _virtual_control
from arm_ftc.core.models import Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.parameters import load_config
from conftest import CONFIG, ROOT, subprocess_env
import numpy as np
import pytest

REFERENCE = json.loads((Path(__file__).parent / 'data' / 'core_c8ab612.json').read_text())


@pytest.mark.parametrize('name', sorted(REFERENCE['runs']))
def test_the_core_equals_c8ab612_within_1e_12(name):
    """Every sampled row of q, q', alpha1, x2c, x2c', tau, psi, theta^, xi1 to 1e-12 relative."""
    trajectory = simulate(load_config(CONFIG / f'{name}.yaml', {'duration': 2.0}))
    assert len(trajectory.t) == 2000 and not trajectory.stop_reason
    rows = REFERENCE['rows']
    for signal, expected in REFERENCE['runs'][name].items():
        expected = np.array(expected)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(trajectory[signal][rows], expected, rtol=1e-12,
                                   atol=1e-12 * scale, err_msg=f'{name}: {signal}')


def explicit_filter_reference(phi1, phi2, alpha, s, r1, r2, substeps):
    """(15) by forward Euler, joint by joint, on Python floats, as the equations read."""
    phi1, phi2 = list(phi1), list(phi2)
    for j, a in enumerate(alpha):
        for _ in range(substeps):
            d = phi1[j] - a
            l1 = -r1[j] * copysign(sqrt(abs(d)), d) + phi2[j]
            sign = float(d > 0) - float(d < 0)  # sign(phi2 - l1) = sign(d): phi2 - l1 = r1 sig(d)
            phi1[j], phi2[j] = phi1[j] + s * l1, phi2[j] - s * r2[j] * sign
    return np.array(phi1), np.array(phi2)


def test_the_explicit_filter_is_the_scalar_equation():
    rng = np.random.default_rng(3)
    f = CommandFilter([30.0, 20.0, 5.0], [30.0, 25.0, 8.0], 1e-3, 10)
    f.reset(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3))
    phi1, phi2 = f.state
    for _ in range(50):
        alpha = rng.uniform(-1, 1, 3)
        f.step(alpha)
        phi1, phi2 = explicit_filter_reference(phi1, phi2, alpha, 1e-4, f.r1, f.r2, 10)
    np.testing.assert_allclose(f.phi1, phi1, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f.phi2, phi2, rtol=1e-13, atol=1e-15)


def test_the_compensation_is_the_scalar_equation():
    h, k1, kappa1, gamma = 1e-4, 10.0, 10.0, 0.6
    xi1, x2c, alpha1 = np.array([0.01, -0.02, 0.0]), np.array([0.3, -0.1, 0.2]), np.zeros(3)
    out, tau, v2 = np.empty(3), np.empty(3), np.empty(3)
    torque_gains = (np.array([4.5]), np.array([2.0]))  # k2, phi2: the torque's, not read here
    _torque_and_compensation(np.zeros(3), x2c, np.zeros(3), alpha1, xi1, *torque_gains,
                             *(np.array([g]) for g in (k1, kappa1, gamma)), h, 10, tau, v2, out)
    for j in range(3):
        x = xi1[j]
        for _ in range(10):
            x = x + h * (-k1 * x + (x2c[j] - alpha1[j]) - kappa1 * copysign(abs(x) ** gamma, x))
        assert out[j] == pytest.approx(x, rel=1e-14, abs=1e-18)


# -- a batch axis: (runs, n) through each kernel gives each run's (n,) answer, to the bit
RUNS = 4


def rows(rng, n, scale=1.0):
    return rng.uniform(-scale, scale, (RUNS, n))


@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
def test_the_filter_kernel_takes_a_batch_axis(discretisation):
    rng = np.random.default_rng(4)
    s, r1, r2 = 1e-4, np.array([30.0, 20.0]), np.array([30.0, 25.0])
    gains = (r1, s, s * r1, s * r2, np.square(s * r1), 10, discretisation == 'implicit')
    phi1, phi2, alpha, sample = rows(rng, 2), rows(rng, 2), rows(rng, 2), rows(rng, 2)
    batch = (phi1.copy(), phi2.copy())
    batch_out = (np.empty((RUNS, 2)), np.empty((RUNS, 2)))
    _step(*batch, alpha, sample, *gains, *batch_out)
    for r in range(RUNS):
        one, out = (phi1[r].copy(), phi2[r].copy()), (np.empty(2), np.empty(2))
        _step(*one, alpha[r], sample[r], *gains, *out)
        for b, o in zip(batch + batch_out, one + out):
            assert np.array_equal(b[r], o)


def test_the_controller_kernels_take_a_batch_axis():
    rng = np.random.default_rng(5)
    gains = tuple(np.array([g]) for g in (10.0, 10.0, 0.6))
    law_gains = tuple(np.array([g]) for g in (4.5, 2.0, 10.0, 10.0, 0.6))
    q, xd, xd_dot, xi1 = rows(rng, 2), rows(rng, 2), rows(rng, 2), rows(rng, 2, 0.01)
    qd, x2c, y_theta = rows(rng, 2), rows(rng, 2), rows(rng, 2)
    batch = [np.empty((RUNS, 2)) for _ in range(6)]
    _virtual_control(q, xd, xd_dot, xi1, *gains, *batch[:3])
    _torque_and_compensation(qd, x2c, y_theta, batch[0], xi1, *law_gains, 1e-4, 10, *batch[3:])
    for r in range(RUNS):
        single = [np.empty(2) for _ in range(6)]
        _virtual_control(q[r], xd[r], xd_dot[r], xi1[r], *gains, *single[:3])
        _torque_and_compensation(qd[r], x2c[r], y_theta[r], single[0], xi1[r], *law_gains,
                                 1e-4, 10, *single[3:])
        for b, s in zip(batch, single):
            assert np.array_equal(b[r], s)


def test_per_joint_arrays_broadcast_over_the_runs():
    """A (n,) reference or gain is read for every run: the same as writing it per run."""
    rng = np.random.default_rng(6)
    gains = tuple(np.array([g]) for g in (10.0, 10.0, 0.6))
    q, xi1, xd, xd_dot = rows(rng, 2), rows(rng, 2, 0.01), rng.uniform(-1, 1, 2), np.ones(2)
    shared = [np.empty((RUNS, 2)) for _ in range(3)]
    tiled = [np.empty((RUNS, 2)) for _ in range(3)]
    _virtual_control(q, xd, xd_dot, xi1, *gains, *shared)
    _virtual_control(q, np.tile(xd, (RUNS, 1)), np.tile(xd_dot, (RUNS, 1)), xi1, *gains, *tiled)
    for a, b in zip(shared, tiled):
        assert np.array_equal(a, b)


def test_backlash_takes_a_batch_axis():
    rng = np.random.default_rng(7)
    torque, last = rows(rng, 2, 3.0), rows(rng, 2, 1.0)
    batch = Backlash([1.0, 1.0], [1.0, 0.5], [-1.0, -0.5], last.copy())
    out = batch.step(torque)
    for r in range(RUNS):
        one = Backlash([1.0, 1.0], [1.0, 0.5], [-1.0, -0.5], last[r])
        assert np.array_equal(out[r], one.step(torque[r]))


@pytest.mark.parametrize('model', [TwoLinkArm(), Puma560ShoulderElbow()],
                         ids=['two_link', 'puma560'])
def test_the_integrator_takes_a_batch_axis(model):
    """A closed form's compiled RK4 and regressor, and the Python RK4, run by run."""
    rng = np.random.default_rng(8)
    q, qd, torque = rows(rng, 2), rows(rng, 2), rows(rng, 2, 5.0)
    q_batch, qd_batch = model.integrate(q, qd, torque, 1e-3, 3)
    y_batch = model.regressor(q, qd, torque, q_batch)
    for r in range(RUNS):
        assert np.array_equal(y_batch[r], model.regressor(q[r], qd[r], torque[r], q_batch[r]))
        q_one, qd_one = model.integrate(q[r], qd[r], torque[r], 1e-3, 3)
        q_py, qd_py = integrator.rk4(integrator.model_acceleration, q[r], qd[r], torque[r],
                                     1e-3, 3, model)
        for a, b, c in ((q_batch[r], q_one, q_py), (qd_batch[r], qd_one, qd_py)):
            assert np.array_equal(a, b) and np.array_equal(b, c)


def test_a_diagonal_gain_updates_theta_as_its_matrices_do():
    """(17) with a diagonal Gamma, by the diagonals of A and B: A theta^ + B Y^T v2, exactly."""
    from arm_ftc.core.controller import BacksteppingController
    rng = np.random.default_rng(9)
    controller = BacksteppingController(
        TwoLinkArm(), k1=7.0, k2=4.5, phi1=3.0, phi2=2.0, kappa1=5.0, gamma=(3, 5),
        adaptation_gain=np.diag([0.1, 0.2, 0.3]), rho=0.8, initial_estimate=[1.6, 1.2, 2.0],
        period=1e-3)
    assert controller._diagonal_update is not None
    for _ in range(20):
        q, qd, x2c, x2c_dot = (rng.uniform(-1, 1, 2) for _ in range(4))
        theta_hat = controller.theta_hat
        alpha1 = controller.virtual_control(q, rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2))
        controller.step(q, qd, alpha1, x2c, x2c_dot)
        y = controller.model.regressor(q, qd, x2c, x2c_dot)
        expected = (controller.estimate_transition @ theta_hat
                    + controller.estimate_input @ (y.T @ (qd - x2c)))
        assert np.array_equal(controller.theta_hat, expected)


def test_a_process_that_runs_no_kernel_does_not_load_numba():
    """The recorder node and the report import the core's modules, not numba (core.compiled)."""
    script = ('import sys; import arm_ftc.nodes.recorder, arm_ftc.analysis.run, arm_ftc.blocks; '
              "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', script], env=subprocess_env(), cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == 'False'

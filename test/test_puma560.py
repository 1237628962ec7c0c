"""The PUMA 560 shoulder-elbow model against its own properties and an independent 6-joint RNE."""
import math

from arm_ftc.core.models.puma560 import Puma560ShoulderElbow
import numpy as np
import pytest
from rigid_body_reference import SerialChainRNE


@pytest.fixture(scope='module')
def model():
    return Puma560ShoulderElbow()


@pytest.fixture(scope='module')
def reference():
    return SerialChainRNE()


def random_state(rng):
    q = rng.uniform(-math.pi, math.pi, 2)
    qd = rng.uniform(-3.0, 3.0, 2)
    v = rng.uniform(-3.0, 3.0, 2)
    a = rng.uniform(-10.0, 10.0, 2)
    return q, qd, v, a


def locked(x):
    """Six-joint vector with joint 1 and the wrist locked at zero."""
    return np.array([0.0, x[0], x[1], 0.0, 0.0, 0.0])


def test_interface(model):
    assert model.n == 2 and model.joint_names == ('joint2', 'joint3')
    assert model.theta.shape == (model.p,) == (len(model.parameter_names),)
    assert np.all(np.isfinite(model.theta))


def test_regressor_reproduces_dynamics(model):
    rng = np.random.default_rng(1)
    for _ in range(200):
        q, qd, v, a = random_state(rng)
        Y = model.regressor(q, qd, v, a)
        assert Y.shape == (2, model.p)
        tau = model.mass_matrix(q) @ a + model.coriolis_matrix(q, qd) @ v + model.gravity_torque(q)
        np.testing.assert_allclose(Y @ model.theta, tau, rtol=0,
                                   atol=1e-10 * (1.0 + np.abs(tau).max()))


def test_regressor_follows_perturbed_parameters():
    # A perturbed mass must move theta, and Y must not hide a dependence on the true values.
    nominal, heavy = Puma560ShoulderElbow(), Puma560ShoulderElbow(m3=6.0, m6=1.5)
    assert not np.allclose(nominal.theta, heavy.theta)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, qd, v, a = random_state(rng)
        np.testing.assert_allclose(nominal.regressor(q, qd, v, a), heavy.regressor(q, qd, v, a))
        tau = heavy.inverse_dynamics(q, qd, v, a)
        np.testing.assert_allclose(heavy.regressor(q, qd, v, a) @
                                   heavy.theta, tau, atol=1e-10 * (1 + abs(tau).max()))


def test_heavier_payload_matches_reference():
    model = Puma560ShoulderElbow(m6=2.0)
    ref = SerialChainRNE(mass=(0.0, 17.4, 4.8, 0.82, 0.34, 2.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, _, a = random_state(rng)
        tau = ref.rne(locked(q), locked(qd), locked(a))[1:3]
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qd, a),
                                   tau, rtol=0, atol=1e-9 * (1 + abs(tau).max()))


def test_mass_matrix_symmetric_positive_definite(model):
    grid = np.linspace(-math.pi, math.pi, 73)
    for q2 in grid:
        for q3 in grid:
            M = model.mass_matrix(np.array([q2, q3]))
            np.testing.assert_array_equal(M, M.T)
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_property3_skew_symmetry(model):
    rng = np.random.default_rng(4)
    eps = 1e-5
    for _ in range(100):
        q, qd, x, _ = random_state(rng)
        Mdot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2.0 * eps)
        N = Mdot - 2.0 * model.coriolis_matrix(q, qd)
        # Central-difference error ~ eps^2 |qd|^3 |M'''| plus rounding ~ 1e-16 |M| / eps.
        tol = 1e-8 * (1.0 + np.abs(qd).max() ** 3)
        assert abs(x @ N @ x) < tol * (x @ x)
        np.testing.assert_allclose(N + N.T, np.zeros((2, 2)), atol=tol)


def test_inverse_dynamics_matches_six_joint_rne(model, reference):
    rng = np.random.default_rng(5)
    for _ in range(200):
        q, qd, _, qdd = random_state(rng)
        tau6 = reference.rne(locked(q), locked(qd), locked(qdd))
        tau = (model.mass_matrix(q) @ qdd + model.coriolis_matrix(q, qd) @ qd
               + model.gravity_torque(q))
        np.testing.assert_allclose(tau, tau6[1:3], rtol=0, atol=1e-9 * (1.0 + np.abs(tau6).max()))


def test_mass_matrix_and_gravity_match_six_joint_rne(model, reference):
    """M(q) column by column and G(q) from the RNE at 20 random states (seven RNEs each)."""
    rng = np.random.default_rng(6)
    zero = np.zeros(6)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        M6 = np.column_stack(
            [reference.rne(locked(q), zero, np.eye(6)[j], gravity=0.0) for j in range(6)])
        np.testing.assert_allclose(model.mass_matrix(q), M6[1:3, 1:3], rtol=0, atol=1e-12)
        G6 = reference.rne(locked(q), zero, zero)
        np.testing.assert_allclose(model.gravity_torque(q), G6[1:3], rtol=0, atol=1e-11)


def test_potential_energy_gradient_is_gravity(model):
    rng = np.random.default_rng(7)
    eps = 1e-6
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 2)
        grad = [(model.potential_energy(q + eps * e) - model.potential_energy(q - eps * e))
                / (2 * eps) for e in np.eye(2)]
        np.testing.assert_allclose(grad, model.gravity_torque(q), rtol=0, atol=1e-7)


def rk4_step(model, q, qd, torque, h):
    def f(q, qd):
        return qd, model.forward_dynamics(q, qd, torque)

    k1q, k1v = f(q, qd)
    k2q, k2v = f(q + 0.5 * h * k1q, qd + 0.5 * h * k1v)
    k3q, k3v = f(q + 0.5 * h * k2q, qd + 0.5 * h * k2v)
    k4q, k4v = f(q + h * k3q, qd + h * k3v)
    return (q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q),
            qd + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))


@pytest.mark.parametrize('q0, qd0', [
    ((0.0, 0.0), (0.0, 0.0)),
    ((0.3, -1.2), (0.5, -0.8)),
    ((-1.5, 2.0), (2.0, 1.0)),
    ((2.5, 0.7), (-1.0, 3.0)),
])
def test_energy_conserved_without_torque(model, q0, qd0):
    h, steps = 1e-3, 5000
    q, qd = np.array(q0, float), np.array(qd0, float)
    zero = np.zeros(2)

    def energy(q, qd):
        return model.kinetic_energy(q, qd) + model.potential_energy(q)

    E0 = energy(q, qd)
    energies, kinetic = [E0], [model.kinetic_energy(q, qd)]
    for _ in range(steps):
        q, qd = rk4_step(model, q, qd, zero, h)
        energies.append(energy(q, qd))
        kinetic.append(model.kinetic_energy(q, qd))
    # Normalise by the energy actually exchanged (the potential's zero is arbitrary).
    scale = max(abs(E0), max(kinetic))
    assert max(kinetic) > 1.0  # the arm really swings under gravity
    assert max(abs(E - E0) for E in energies) / scale < 1e-6


def test_forward_dynamics_matches_solve(model):
    rng = np.random.default_rng(8)
    for _ in range(200):
        q, qd, _, _ = random_state(rng)
        torque = rng.uniform(-50.0, 50.0, 2)
        bias = model.coriolis_matrix(q, qd) @ qd + model.gravity_torque(q)
        expected = np.linalg.solve(model.mass_matrix(q), torque - bias)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, torque), expected, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qd, expected), torque, rtol=0,
                                   atol=1e-10)

"""The plant: energy conservation, RK4's fourth order, and the zero-order-held backlash torque."""
from arm_ftc.core.backlash import Backlash
from arm_ftc.core.models import Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.core.plant import Plant
import numpy as np
import pytest


def unit_backlash():
    return Backlash([1.0, 1.0], [1.0, 1.0], [-1.0, -1.0])


def energy(model, q, qd):
    """Kinetic energy 1/2 q'^T M q' (from M, written here) plus the model's potential energy."""
    return 0.5 * qd @ model.mass_matrix(q) @ qd + model.potential_energy(q)


@pytest.mark.parametrize('model', [TwoLinkArm(),
                         Puma560ShoulderElbow()], ids=['two_link', 'puma560'])
def test_zero_torque_conserves_energy(model):
    """No torque, no friction: T + U is a constant of motion; RK4 at 1 ms keeps it to ~1e-11."""
    plant = Plant(model, unit_backlash(), period=1e-3, substeps=1,
                  initial_position=[0.3, -1.0], initial_velocity=[1.5, -2.0])
    e0 = energy(model, plant.q, plant.qd)
    drift, travel = 0.0, 0.0
    for _ in range(4000):
        psi = plant.step(np.zeros(2))
        assert np.all(psi == 0.0)  # tau = 0 stays inside the play around phi(0) = 0
        drift = max(drift, abs(energy(model, plant.q, plant.qd) - e0))
        travel = max(travel, np.abs(plant.q - [0.3, -1.0]).max())
    assert travel > 1.0  # it really moved (and exchanged kinetic and potential energy)
    assert drift < 1e-9 * abs(e0)


@pytest.mark.parametrize('model', [TwoLinkArm(),
                         Puma560ShoulderElbow()], ids=['two_link', 'puma560'])
def test_rk4_is_fourth_order(model):
    """Error at t = 1 s of one plant period with N RK4 substeps shrinks ~16x per halving of 1/N."""
    def end_state(substeps):
        plant = Plant(model, unit_backlash(), period=1.0, substeps=substeps,
                      initial_position=[0.3, -1.0], initial_velocity=[1.5, -2.0])
        plant.step(np.array([4.0, -3.0]))   # psi = (3, -2), held over the period
        return np.concatenate([plant.q, plant.qd])

    reference = end_state(3200)
    errors = [np.abs(end_state(n) - reference).max() for n in (25, 50, 100)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(13.0 < r < 19.0 for r in ratios), (errors, ratios)


def rk4_reference(model, q, qd, torque, t, steps):
    """Classical RK4 on the first-order system (q, q'), written independently of the plant."""
    x = np.concatenate([q, qd])
    n = len(q)

    def f(x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], torque)])

    h = t / steps
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:n], x[n:]


def test_zoh_applies_and_holds_the_backlash_output():
    model = TwoLinkArm()
    backlash = Backlash([1.0, 2.0], [1.0, 0.5], [-1.0, -0.5])
    plant = Plant(model, backlash, period=0.01, substeps=2, initial_position=[0.2, 0.4],
                  initial_velocity=[0.0, 0.0])
    q0, qd0 = plant.q.copy(), plant.qd.copy()
    tau = np.array([3.0, -1.5])
    psi = plant.step(tau)
    # By hand: joint 1 right branch 1 (3 - 1) = 2; joint 2 left branch 2 (-1.5 + 0.5) = -2.
    np.testing.assert_allclose(psi, [2.0, -2.0], atol=1e-15)
    np.testing.assert_array_equal(plant.effort, psi)
    # The motion over the period is that of psi held constant (not of tau).
    q_ref, qd_ref = rk4_reference(model, q0, qd0, np.array([2.0, -2.0]), 0.01, 400)
    np.testing.assert_allclose(plant.q, q_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(plant.qd, qd_ref, rtol=0, atol=1e-9)
    q_tau, _ = rk4_reference(model, q0, qd0, tau, 0.01, 400)
    assert np.abs(plant.q - q_tau).max() > 1e-6
    # Next sample inside the play (joint 1: [psi + Sl, psi + Sr] = [1, 3]; joint 2: psi/D + [Sl,
    # Sr] = [-1.5, -0.5]): the gear holds its output.
    q1, qd1 = plant.q.copy(), plant.qd.copy()
    psi = plant.step(np.array([1.2, -0.6]))
    np.testing.assert_allclose(psi, [2.0, -2.0], atol=1e-15)
    q_ref, qd_ref = rk4_reference(model, q1, qd1, np.array([2.0, -2.0]), 0.01, 400)
    np.testing.assert_allclose(plant.q, q_ref, rtol=0, atol=1e-10)
    # And out again on the other side of the play: joint 1 left branch 1 (0.5 + 1) = 1.5.
    psi = plant.step(np.array([0.5, -0.6]))
    np.testing.assert_allclose(psi, [1.5, -2.0], atol=1e-15)

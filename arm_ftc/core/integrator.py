"""
Classical RK4 for an arm, q'' = acceleration(q, q', torque), with the torque held.

One definition, run two ways: as Python, for a model whose dynamics is a Python call
(Pinocchio's ABA), and compiled by numba inside a closed-form model's own kernel (`compiled`),
where the whole period is then one call. The stages' arithmetic is two elementwise kernels
(core.compiled), so q, q' and the torque may have any leading shape, e.g. (runs, n) for a batch,
when `acceleration` takes that shape.
"""
from arm_ftc.core.compiled import elementwise, inline
import numpy as np


def rk4(acceleration, q, qd, torque, h, steps, parameters):
    """Return (q, q') after `steps` RK4 steps of h; acceleration(q, q', torque, parameters)."""
    half = 0.5 * h
    for _ in range(steps):
        a1 = acceleration(q, qd, torque, parameters)
        q2, qd2 = _stage(q, qd, qd, a1, half)
        a2 = acceleration(q2, qd2, torque, parameters)
        q3, qd3 = _stage(q, qd, qd2, a2, half)
        a3 = acceleration(q3, qd3, torque, parameters)
        q4, qd4 = _stage(q, qd, qd3, a3, h)
        a4 = acceleration(q4, qd4, torque, parameters)
        q, qd = _combine(q, qd, (qd2, qd3, qd4), (a1, a2, a3, a4), h)
    return q, qd


@elementwise
def _stage(q, qd, velocity, acceleration, c):
    """Return the stage's point (q + c velocity, q' + c acceleration), elementwise."""
    q_out, qd_out = np.empty_like(q), np.empty_like(qd)
    for i in range(q.size):
        q_out.flat[i] = q.flat[i] + c * velocity.flat[i]
        qd_out.flat[i] = qd.flat[i] + c * acceleration.flat[i]
    return q_out, qd_out


@elementwise
def _combine(q, qd, velocities, accelerations, h):
    """
    Return q + h/6 (q' + 2 q2' + 2 q3' + q4'), q' + h/6 (a1 + 2 a2 + 2 a3 + a4), elementwise.

    velocities = (q2', q3', q4') and accelerations = (a1, a2, a3, a4) of the four stages.
    """
    qd2, qd3, qd4 = velocities
    a1, a2, a3, a4 = accelerations
    sixth = h / 6.0
    q_out, qd_out = np.empty_like(q), np.empty_like(qd)
    for i in range(q.size):
        v = qd.flat[i]
        q_out.flat[i] = q.flat[i] + sixth * (v + 2.0 * qd2.flat[i] + 2.0 * qd3.flat[i]
                                             + qd4.flat[i])
        qd_out.flat[i] = v + sixth * (a1.flat[i] + 2.0 * a2.flat[i] + 2.0 * a3.flat[i]
                                      + a4.flat[i])
    return q_out, qd_out


# The same function for a compiled caller (a closed-form model's `integrate` kernel): inlined
# into it, so that the caller's acceleration kernel is a constant of the caller and the caller
# can be cached on disk (a kernel passed as a run-time value cannot).
compiled = inline(rk4)


def model_acceleration(q, qd, torque, model):
    """Return model.forward_dynamics(q, q', torque): `rk4`'s acceleration of a Python model."""
    return model.forward_dynamics(q, qd, torque)

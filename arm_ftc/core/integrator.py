"""
Classical RK4 for an arm, q'' = acceleration(q, q', torque), with the torque held.

One definition, run two ways: as Python, for a model whose dynamics is a Python call
(Pinocchio's ABA), and compiled by numba inside a closed-form model's own kernel (`compiled`),
where the whole period is then one call. The stages' arithmetic is two elementwise kernels
(core.compiled), so q, q' and the torque may have any leading shape, e.g. (runs, n) for a batch,
when `acceleration` takes that shape.
"""
from arm_ftc.core.compiled import elementwise, inline


def rk4(acceleration, q, qd, torque, h, steps, parameters):
    """
    Return (q, q') after `steps` RK4 steps of h; acceleration(q, q', torque, parameters).

    The stages' points go into arrays allocated once per call and each step's result into two
    new ones (q and q' are the caller's and are not written): no kernel returns an array, as
    from Python a kernel's call costs several times more when it allocates what it returns.
    """
    half = 0.5 * h
    # new arrays of q's and q''s shape: a copy is numpy's cheapest call that makes one
    q_stage = q.copy()
    qd2, qd3, qd4 = qd.copy(), qd.copy(), qd.copy()
    for _ in range(steps):
        a1 = acceleration(q, qd, torque, parameters)
        _stage(q, qd, qd, a1, half, q_stage, qd2)
        a2 = acceleration(q_stage, qd2, torque, parameters)
        _stage(q, qd, qd2, a2, half, q_stage, qd3)
        a3 = acceleration(q_stage, qd3, torque, parameters)
        _stage(q, qd, qd3, a3, h, q_stage, qd4)
        a4 = acceleration(q_stage, qd4, torque, parameters)
        q_next, qd_next = q.copy(), qd.copy()
        _combine(q, qd, qd2, qd3, qd4, a1, a2, a3, a4, h, q_next, qd_next)
        q, qd = q_next, qd_next
    return q, qd


@elementwise
def _stage(q, qd, velocity, acceleration, c, q_out, qd_out):
    """Write the stage's point (q + c velocity, q' + c acceleration) into q_out, qd_out."""
    for i in range(q.size):
        q_out.flat[i] = q.flat[i] + c * velocity.flat[i]
        qd_out.flat[i] = qd.flat[i] + c * acceleration.flat[i]


@elementwise
def _combine(q, qd, qd2, qd3, qd4, a1, a2, a3, a4, h, q_out, qd_out):
    """
    Write q + h/6 (q' + 2 q2' + 2 q3' + q4'), q' + h/6 (a1 + 2 a2 + 2 a3 + a4) into the outs.

    q2', q3', q4' and a1 .. a4 are the four stages' velocities and accelerations.
    """
    sixth = h / 6.0
    for i in range(q.size):
        v = qd.flat[i]
        q_out.flat[i] = q.flat[i] + sixth * (v + 2.0 * qd2.flat[i] + 2.0 * qd3.flat[i]
                                             + qd4.flat[i])
        qd_out.flat[i] = v + sixth * (a1.flat[i] + 2.0 * a2.flat[i] + 2.0 * a3.flat[i]
                                      + a4.flat[i])


# The same function for a compiled caller (a closed-form model's `integrate` kernel): inlined
# into it, so that the caller's acceleration kernel is a constant of the caller and the caller
# can be cached on disk (a kernel passed as a run-time value cannot).
compiled = inline(rk4)


def model_acceleration(q, qd, torque, model):
    """Return model.forward_dynamics(q, q', torque): `rk4`'s acceleration of a Python model."""
    return model.forward_dynamics(q, qd, torque)

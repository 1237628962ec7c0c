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
    """
    Return (q, q') after `steps` RK4 steps of h; acceleration(q, q', torque, parameters).

    Each step works in one new array of six rows: the stage's point (q, q'), where the step's
    result ends, the running sums of the velocities and accelerations, weighted as the
    combination reads them, and the step's start (q, q'), so that a kernel's call takes few
    arrays (its cost grows with them) and returns none (a kernel that allocates what it returns
    costs several times more). q and q' are the caller's and are not written; the results are
    rows of the last step's array.
    """
    half = 0.5 * h
    for _ in range(steps):
        work = np.empty((6,) + q.shape)
        q_stage, qd_stage = work[0], work[1]
        a1 = acceleration(q, qd, torque, parameters)
        _start(q, qd, a1, half, work)
        a2 = acceleration(q_stage, qd_stage, torque, parameters)
        _stage(a2, half, work)
        a3 = acceleration(q_stage, qd_stage, torque, parameters)
        _stage(a3, h, work)
        a4 = acceleration(q_stage, qd_stage, torque, parameters)
        _combine(a4, h, work)
        q, qd = q_stage, qd_stage
    return q, qd


@elementwise
def _start(q, qd, acceleration, c, work):
    """
    Begin a step at (q, q'): keep it in work[4], work[5]; the first stage's point in work[0:2].

    The first stage's velocity q' and acceleration a start the sums work[2], work[3] (weight 1).
    """
    size = q.size
    for i in range(size):
        v = qd.flat[i]
        a = acceleration.flat[i]
        work.flat[4 * size + i] = q.flat[i]
        work.flat[5 * size + i] = v
        work.flat[2 * size + i] = v
        work.flat[3 * size + i] = a
        _point(work, size, i, c, v, a)


@elementwise
def _stage(acceleration, c, work):
    """
    Write the next stage's point over this one's in work[0], work[1].

    This stage's velocity is work[1] and its acceleration `acceleration`; both are added into
    the sums work[2], work[3] with weight 2.
    """
    size = acceleration.size
    for i in range(size):
        v = work.flat[size + i]
        a = acceleration.flat[i]
        work.flat[2 * size + i] = work.flat[2 * size + i] + 2.0 * v
        work.flat[3 * size + i] = work.flat[3 * size + i] + 2.0 * a
        _point(work, size, i, c, v, a)


@inline
def _point(work, size, i, c, v, a):
    """Write element i of the stage's point (q + c v, q' + c a), from the start work[4:6]."""
    work.flat[i] = work.flat[4 * size + i] + c * v
    work.flat[size + i] = work.flat[5 * size + i] + c * a


@elementwise
def _combine(acceleration, h, work):
    """
    Write q + h/6 (q' + 2 q2' + 2 q3' + q4'), q' + h/6 (a1 + 2 a2 + 2 a3 + a4) into work[0:2].

    The last stage's velocity q4' is work[1], its acceleration a4 `acceleration`; work[2] and
    work[3] hold the sums of the three stages before it, in the same order, and work[4:6] the
    step's start (q, q').
    """
    sixth = h / 6.0
    size = acceleration.size
    for i in range(size):
        v4 = work.flat[size + i]
        work.flat[i] = work.flat[4 * size + i] + sixth * (work.flat[2 * size + i] + v4)
        work.flat[size + i] = work.flat[5 * size + i] + sixth * (work.flat[3 * size + i]
                                                                 + acceleration.flat[i])


# The same function for a compiled caller (a closed-form model's `integrate` kernel): inlined
# into it, so that the caller's acceleration kernel is a constant of the caller and the caller
# can be cached on disk (a kernel passed as a run-time value cannot).
compiled = inline(rk4)


def model_acceleration(q, qd, torque, model):
    """Return model.forward_dynamics(q, q', torque): `rk4`'s acceleration of a Python model."""
    return model.forward_dynamics(q, qd, torque)

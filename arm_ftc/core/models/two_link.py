"""Example 1 of the paper: a two-link arm in the horizontal plane (G = 0)."""
from arm_ftc.core import integrator
from arm_ftc.core.compiled import allocating, elementwise, floats
from arm_ftc.core.models.base import ArmModel, assemble, entries, trig
from arm_ftc.core.models.closed_form import solve_2x2, write_state
import numpy as np


class TwoLinkArm(ArmModel):
    """M, C and Y exactly as the paper's Example 1 gives them; theta = (a1, a2, a3)."""

    parameter_names = ('a1', 'a2', 'a3')

    def __init__(self, I1=0.52, I2=0.41, m1=1.6, m2=1.7, L1=2.0, L2=1.8, Lc1=1.1, Lc2=1.2,
                 joint_names=('joint1', 'joint2')):
        # L2 does not enter the dynamics; it is kept so the arm's geometry is complete.
        self.link_length = (L1, L2)
        self.joint_names = tuple(joint_names)
        a1 = I1 + m1 * Lc1 ** 2 + m2 * L1 ** 2 + I2 + m2 * Lc2 ** 2
        a2 = m2 * L1 * Lc2
        a3 = I2 + m2 * Lc2 ** 2
        self.theta = np.array([a1, a2, a3])

    batched = True

    def mass_matrix(self, q):
        a1, a2, a3 = self.theta.tolist()
        c2, _ = trig(entries(q)[1])
        return assemble([[a1 + 2.0 * a2 * c2, a3 + a2 * c2],
                         [a3 + a2 * c2, a3]])

    def coriolis_matrix(self, q, qd):
        a2 = float(self.theta[1])
        _, s2 = trig(entries(q)[1])
        qd1, qd2 = entries(qd)
        h = a2 * s2
        return assemble([[-h * qd2, -h * (qd1 + qd2)],
                         [h * qd1, 0.0]])

    def gravity_torque(self, q):
        return np.zeros(np.shape(q))

    def regressor(self, q, qd, v, a):
        q = floats(q)
        out = np.empty(q.shape[:-1] + (2, 3))
        _regressor(q, floats(qd), floats(v), floats(a), out)
        return out

    def forward_dynamics(self, q, qd, torque):
        return _acceleration(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                             np.asarray(torque, dtype=float), self.theta)

    def integrate(self, q, qd, torque, h, steps):
        q, qd = floats(q), floats(qd)
        q_out, qd_out = np.empty(q.shape), np.empty(qd.shape)
        _integrate(q, qd, floats(torque), h, steps, self.theta, q_out, qd_out)
        return q_out, qd_out


@elementwise
def _regressor(q, qd, v, a, out):
    """
    Y(q, q', v, a) of Example 1 into out, shape (..., 2, 3), one matrix per leading index.

    The inputs are read modulo their size (core.compiled), two entries per matrix.
    """
    for r in range(out.size // 6):
        j = 2 * r
        q2 = q.flat[(j + 1) % q.size]
        qd1, qd2 = qd.flat[j % qd.size], qd.flat[(j + 1) % qd.size]
        v1, v2 = v.flat[j % v.size], v.flat[(j + 1) % v.size]
        a1, a2 = a.flat[j % a.size], a.flat[(j + 1) % a.size]
        c2, s2 = np.cos(q2), np.sin(q2)
        row = out.flat
        k = 6 * r
        row[k], row[k + 1], row[k + 2] = (
            a1, 2.0 * c2 * a1 + c2 * a2 - s2 * qd2 * v1 - s2 * (qd1 + qd2) * v2, a2)
        row[k + 3], row[k + 4], row[k + 5] = 0.0, c2 * a1 + s2 * qd1 * v1, a1 + a2


@allocating
def _acceleration(q, qd, torque, theta):
    """
    Return q'' = M^-1 (torque - C q') in closed form (a 2x2 solve), for q of shape (..., 2).

    q' and the torque are read modulo their size (core.compiled).
    Compiled: RK4 calls it 4 times a substep, and numpy's general solver costs more than the
    arithmetic on arrays this small.
    """
    a1, a2, a3 = theta[0], theta[1], theta[2]
    out = np.empty(q.shape)
    for r in range(q.size // 2):
        j = 2 * r
        c2, s2 = np.cos(q.flat[j + 1]), np.sin(q.flat[j + 1])
        h = a2 * s2
        qd1, qd2 = qd.flat[j % qd.size], qd.flat[(j + 1) % qd.size]
        out.flat[j], out.flat[j + 1] = solve_2x2(
            a1 + 2.0 * a2 * c2, a3 + a2 * c2, a3,
            torque.flat[j % torque.size] + h * qd2 * qd1 + h * (qd1 + qd2) * qd2,
            torque.flat[(j + 1) % torque.size] - h * qd1 * qd1)
    return out


@allocating
def _integrate(q, qd, torque, h, steps, theta, q_out, qd_out):
    """RK4 (core.integrator) on `_acceleration`, compiled into one call, into q_out, qd_out."""
    q_end, qd_end = integrator.compiled(_acceleration, q, qd, torque, h, steps, theta)
    write_state(q_end, qd_end, q_out, qd_out)

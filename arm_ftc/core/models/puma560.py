"""
Shoulder and elbow (joints 2 and 3) of the PUMA 560 under gravity.

Parameters are those of Armstrong, Khatib and Burdick (1986) as tabulated in Corke's Robotics
Toolbox (standard DH, theta_i = q_i, no offsets).

Derivation assumptions
----------------------
* Joint 1 and the wrist joints 4-6 are locked at zero; links 4-6 ride rigidly on the forearm
  (link 3) in their zero poses, so the model is the shoulder-elbow block of the six-joint model
  at q1 = q4 = q5 = q6 = 0 with zero rates and accelerations of the locked joints.
* With joint 1 at zero, z1 = z2 = -y0 and all centres of mass move in the x0-z0 plane; only the
  link inertia about the axis parallel to y0 enters (Izz of links 2 and 4, Iyy of 3, 5 and 6).
* Motor inertia is reflected as G^2 Jm on the diagonal of M (constant, no gyroscopic coupling),
  as Corke's toolbox does.  Gravity g acts along -z0.  No friction.

In the planar picture, with u = (c2, s2), w = (c23, s23) and their left normals u', w', the centre
of mass of link 2 is  (a2 + r2x) u + r2y u'  and of link k = 3..6  a2 u + alpha_k w + beta_k w'
with

  alpha_3 = a3 + r3x,  beta_3 = r3z;       alpha_4 = a3,  beta_4 = d4 + r4y;
  alpha_5 = a3,        beta_5 = d4;        alpha_6 = a3,  beta_6 = d4 + r6z.

Parameters theta (7 base parameters; a2 and g are known geometry and enter Y directly, so the
forearm first moments are shared by the coupling and the gravity terms):
  m11_const = Izz2 + m2 ((a2 + r2x)^2 + r2y^2) + (m3+..+m6) a2^2 + Ip + G2^2 Jm
  m12_const = Ip = sum_k (m_k (alpha_k^2 + beta_k^2) + I_k)      (k = 3..6)
  m22       = Ip + G3^2 Jm
  upper_mx  = m2 (a2 + r2x) + (m3+..+m6) a2,   upper_my = m2 r2y
  fore_mx   = sum_k m_k alpha_k,               fore_mz  = sum_k m_k beta_k

With h = a2 (fore_mx c3 - fore_mz s3) and k = a2 (fore_mx s3 + fore_mz c3) = -dh/dq3:
  M = [[m11_const + 2 h, m12_const + h],
       [m12_const + h,   m22          ]]
  C = [[-k q3', -k (q2' + q3')],
       [ k q2',  0            ]]                      (Christoffel symbols of M)
  G = [g (upper_mx c2 - upper_my s2) + g3,  g3],  g3 = g (fore_mx c23 - fore_mz s23)
  U = g (upper_mx s2 + upper_my c2 + fore_mx s23 + fore_mz c23),  so dU/dq = G.
"""
from arm_ftc.core import integrator
from arm_ftc.core.compiled import allocating, elementwise, floats
from arm_ftc.core.models.base import ArmModel, assemble, entries, trig
from arm_ftc.core.models.closed_form import solve_2x2, write_state
import numpy as np


class Puma560ShoulderElbow(ArmModel):
    """PUMA 560 joints 2 and 3 with gravity; see the module docstring for M, C, G and theta."""

    parameter_names = ('m11_const', 'm12_const', 'm22', 'upper_mx', 'upper_my', 'fore_mx',
                       'fore_mz')

    def __init__(self, a2=0.4318, a3=0.0203, d3=0.15005, d4=0.4318,
                 m2=17.4, m3=4.8, m4=0.82, m5=0.34, m6=0.09,
                 r2=(-0.3638, 0.006, 0.2275), r3=(-0.0203, -0.0141, 0.070), r4=(0.0, 0.019, 0.0),
                 r5=(0.0, 0.0, 0.0), r6=(0.0, 0.0, 0.032),
                 I2=(0.130, 0.524, 0.539), I3=(0.066, 0.086, 0.0125), I4=(1.8e-3, 1.3e-3, 1.8e-3),
                 I5=(0.3e-3, 0.4e-3, 0.3e-3), I6=(0.15e-3, 0.15e-3, 0.04e-3),
                 Jm=200e-6, G2=107.815, G3=-53.7063, g=9.81,
                 joint_names=('joint2', 'joint3')):
        self.joint_names = tuple(joint_names)
        # d3 only shifts the forearm along the joint axes and does not enter the dynamics; it is
        # kept so the geometry is complete.
        self.dh = {'a2': a2, 'a3': a3, 'd3': d3, 'd4': d4}
        self.a2 = float(a2)
        self.g = float(g)

        # Forearm and wrist links: (mass, offset along x3, offset along z3, inertia about y0 axis).
        # Link 4's z4 and links 3, 5, 6's y axes are the ones parallel to y0 in the locked pose.
        distal = [
            (m3, a3 + r3[0], r3[2], I3[1]),
            (m4, a3, d4 + r4[1], I4[2]),
            (m5, a3 + r5[0], d4 + r5[2], I5[1]),
            (m6, a3 + r6[0], d4 + r6[2], I6[1]),
        ]
        m_distal = sum(m for m, _, _, _ in distal)
        ip = sum(m * (al ** 2 + be ** 2) + i for m, al, be, i in distal)
        fore_mx = sum(m * al for m, al, _, _ in distal)
        fore_mz = sum(m * be for m, _, be, _ in distal)
        upper_x, upper_y = a2 + r2[0], r2[1]

        m11_const = (I2[2] + m2 * (upper_x ** 2 + upper_y ** 2) + m_distal * a2 ** 2 + ip
                     + G2 ** 2 * Jm)
        m22 = ip + G3 ** 2 * Jm
        upper_mx = m2 * upper_x + m_distal * a2
        upper_my = m2 * upper_y
        self.theta = np.array([m11_const, ip, m22, upper_mx, upper_my, fore_mx, fore_mz])

    batched = True

    def mass_matrix(self, q):
        p11, p12, p22, _, _, fx, fz = self.theta.tolist()
        c3, s3 = trig(entries(q)[1])
        h = self.a2 * (fx * c3 - fz * s3)
        return assemble([[p11 + 2.0 * h, p12 + h],
                         [p12 + h, p22]])

    def coriolis_matrix(self, q, qd):
        fx, fz = self.theta[5:7].tolist()
        c3, s3 = trig(entries(q)[1])
        qd2, qd3 = entries(qd)
        k = self.a2 * (fx * s3 + fz * c3)
        return assemble([[-k * qd3, -k * (qd2 + qd3)],
                         [k * qd2, 0.0]])

    def gravity_torque(self, q):
        _, _, _, ux, uy, fx, fz = self.theta.tolist()
        g = self.g
        q2, q3 = entries(q)
        c2, s2 = trig(q2)
        c23, s23 = trig(q2 + q3)
        g3 = g * (fx * c23 - fz * s23)
        return assemble([g * (ux * c2 - uy * s2) + g3, g3])

    def potential_energy(self, q):
        _, _, _, ux, uy, fx, fz = self.theta.tolist()
        q2, q3 = entries(q)
        c2, s2 = trig(q2)
        c23, s23 = trig(q2 + q3)
        return self.g * (ux * s2 + uy * c2 + fx * s23 + fz * c23)

    def regressor(self, q, qd, v, a):
        q = floats(q)
        out = np.empty(q.shape[:-1] + (2, 7))
        _regressor(q, floats(qd), floats(v), floats(a), self.a2, self.g, out)
        return out

    def forward_dynamics(self, q, qd, torque):
        return _acceleration(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                             np.asarray(torque, dtype=float), (self.theta, self.a2, self.g))

    def integrate(self, q, qd, torque, h, steps):
        q, qd = floats(q), floats(qd)
        q_out, qd_out = np.empty(q.shape), np.empty(qd.shape)
        _integrate(q, qd, floats(torque), h, steps, self.theta, self.a2, self.g, q_out, qd_out)
        return q_out, qd_out


@elementwise
def _regressor(q, qd, v, a, a2, g, out):
    """
    Y(q, q', v, a) into out, shape (..., 2, 7), one matrix per leading index.

    The inputs are read modulo their size (core.compiled), two entries per matrix.
    """
    for r in range(out.size // 14):
        j = 2 * r
        q2, q3 = q.flat[j % q.size], q.flat[(j + 1) % q.size]
        qd2, qd3 = qd.flat[j % qd.size], qd.flat[(j + 1) % qd.size]
        v2, v3 = v.flat[j % v.size], v.flat[(j + 1) % v.size]
        acc2, acc3 = a.flat[j % a.size], a.flat[(j + 1) % a.size]
        c2, s2 = np.cos(q2), np.sin(q2)
        c3, s3 = np.cos(q3), np.sin(q3)
        q23 = q2 + q3
        c23, s23 = np.cos(q23), np.sin(q23)
        # Velocity products that multiply k in C v, row by row.
        w1 = qd3 * v2 + (qd2 + qd3) * v3
        w2 = qd2 * v2
        acc1 = 2.0 * acc2 + acc3
        row, k = out.flat, 14 * r
        row[k], row[k + 1], row[k + 2], row[k + 3], row[k + 4] = (
            acc2, acc3, 0.0, g * c2, -g * s2)
        row[k + 5] = a2 * (c3 * acc1 - s3 * w1) + g * c23
        row[k + 6] = -a2 * (s3 * acc1 + c3 * w1) - g * s23
        row[k + 7], row[k + 8], row[k + 9], row[k + 10], row[k + 11] = (
            0.0, acc2, acc3, 0.0, 0.0)
        row[k + 12] = a2 * (c3 * acc2 + s3 * w2) + g * c23
        row[k + 13] = a2 * (c3 * w2 - s3 * acc2) - g * s23


@allocating
def _acceleration(q, qd, torque, parameters):
    """
    Return q'' = M^-1 (torque - C q' - G) in closed form (a 2x2 solve), for q of shape (..., 2).

    Compiled: RK4 calls it 4 times a substep, and numpy's general solver costs more than the
    arithmetic on arrays this small. `parameters` is (theta, a2, g); q' and the torque are read
    modulo their size (core.compiled).
    """
    theta, a2, g = parameters
    p11, p12, p22, ux, uy, fx, fz = (theta[0], theta[1], theta[2], theta[3], theta[4],
                                     theta[5], theta[6])
    out = np.empty(q.shape)
    for r in range(q.size // 2):
        j = 2 * r
        q2, q3 = q.flat[j], q.flat[j + 1]
        qd2, qd3 = qd.flat[j % qd.size], qd.flat[(j + 1) % qd.size]
        c3, s3 = np.cos(q3), np.sin(q3)
        q23 = q2 + q3
        h = a2 * (fx * c3 - fz * s3)
        k = a2 * (fx * s3 + fz * c3)
        g3 = g * (fx * np.cos(q23) - fz * np.sin(q23))
        g2 = g * (ux * np.cos(q2) - uy * np.sin(q2)) + g3
        out.flat[j], out.flat[j + 1] = solve_2x2(
            p11 + 2.0 * h, p12 + h, p22,
            torque.flat[j % torque.size] + k * qd3 * qd2 + k * (qd2 + qd3) * qd3 - g2,
            torque.flat[(j + 1) % torque.size] - k * qd2 * qd2 - g3)
    return out


@allocating
def _integrate(q, qd, torque, h, steps, theta, a2, g, q_out, qd_out):
    """RK4 (core.integrator) on `_acceleration`, compiled into one call, into q_out, qd_out."""
    q_end, qd_end = integrator.compiled(_acceleration, q, qd, torque, h, steps, (theta, a2, g))
    write_state(q_end, qd_end, q_out, qd_out)

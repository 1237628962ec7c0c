"""
Independent reference: recursive Newton-Euler for the full six-joint PUMA 560 (standard DH).

Written from the DH table alone, without any of the model's planar simplifications, so that the
2x2 shoulder-elbow model can be checked against it with the other joints locked.  Everything is
resolved in the base frame.
"""
import numpy as np

DEG = np.pi / 180.0

# Standard DH: (a_i, d_i, alpha_i) of links 1..6 (Armstrong, Khatib and Burdick 1986 / Corke).
PUMA_DH = (
    (0.0, 0.0, 90.0 * DEG),
    (0.4318, 0.0, 0.0),
    (0.0203, 0.15005, -90.0 * DEG),
    (0.0, 0.4318, 90.0 * DEG),
    (0.0, 0.0, -90.0 * DEG),
    (0.0, 0.0, 0.0),
)
# Link 1 hangs on the locked joint 1, so its mass cannot matter; zero keeps that honest.
PUMA_MASS = (0.0, 17.4, 4.8, 0.82, 0.34, 0.09)
PUMA_COM = (
    (0.0, 0.0, 0.0),
    (-0.3638, 0.006, 0.2275),
    (-0.0203, -0.0141, 0.070),
    (0.0, 0.019, 0.0),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.032),
)
PUMA_INERTIA = (
    (0.0, 0.0, 0.0),
    (0.130, 0.524, 0.539),
    (0.066, 0.086, 0.0125),
    (1.8e-3, 1.3e-3, 1.8e-3),
    (0.3e-3, 0.4e-3, 0.3e-3),
    (0.15e-3, 0.15e-3, 0.04e-3),
)
JM = 200e-6
# Reflected motor inertia G^2 Jm only for the two joints the reduced model keeps.
PUMA_MOTOR = (0.0, 107.815 ** 2 * JM, (-53.7063) ** 2 * JM, 0.0, 0.0, 0.0)


def dh_transform(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


class SerialChainRNE:
    def __init__(self, dh=PUMA_DH, mass=PUMA_MASS, com=PUMA_COM, inertia=PUMA_INERTIA,
                 motor=PUMA_MOTOR, gravity=9.81):
        self.dh = [tuple(map(float, row)) for row in dh]
        self.mass = np.asarray(mass, float)
        self.com = np.asarray(com, float)
        self.inertia = [np.diag(i) for i in np.asarray(inertia, float)]
        self.motor = np.asarray(motor, float)
        self.gravity = float(gravity)
        self.n = len(self.dh)

    def frames(self, q):
        """Base-frame poses T_0 .. T_n (T_0 is the identity)."""
        T = [np.eye(4)]
        for (a, d, alpha), qi in zip(self.dh, q):
            T.append(T[-1] @ dh_transform(qi, d, a, alpha))
        return T

    def rne(self, q, qd, qdd, gravity=None):
        g = self.gravity if gravity is None else gravity
        q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
        T = self.frames(q)
        n = self.n
        w = np.zeros(3)
        wd = np.zeros(3)
        # Accelerating the base upwards at g is equivalent to gravity along -z0.
        acc_o = np.array([0.0, 0.0, g])
        F, N, com_w, org = [], [], [], [T[0][:3, 3]]
        for i in range(n):
            z = T[i][:3, 2]
            o_prev = T[i][:3, 3]
            R, o = T[i + 1][:3, :3], T[i + 1][:3, 3]
            w_new = w + z * qd[i]
            wd = wd + z * qdd[i] + np.cross(w, z * qd[i])
            w = w_new
            p = o - o_prev
            acc_o = acc_o + np.cross(wd, p) + np.cross(w, np.cross(w, p))
            rc = R @ self.com[i]
            acc_c = acc_o + np.cross(wd, rc) + np.cross(w, np.cross(w, rc))
            Iw = R @ self.inertia[i] @ R.T
            F.append(self.mass[i] * acc_c)
            N.append(Iw @ wd + np.cross(w, Iw @ w))
            com_w.append(o + rc)
            org.append(o)
        tau = np.zeros(n)
        f = np.zeros(3)
        nn = np.zeros(3)
        for i in reversed(range(n)):
            o_prev, o = org[i], org[i + 1]
            nn = nn + N[i] + np.cross(com_w[i] - o_prev, F[i]) + np.cross(o - o_prev, f)
            f = f + F[i]
            tau[i] = nn @ T[i][:3, 2] + self.motor[i] * qdd[i]
        return tau

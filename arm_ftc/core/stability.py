"""
The discrete-time stability rule of the controller's two loops at control period h.

docs/urdf.md derives it. Near the reference, the torque law (16) acts on the velocity error
x2~ = q' - x2c through the inertia: M(q) x2~' = -K x2~ + ..., with K = diag(k2 + phi2) (the
finite-time term phi2 sig^gamma(x2~) counted at |x2~| = 1; below that it only leaves a chatter of
amplitude about (h phi2 / (2 M_jj))^(1 / (1 - gamma)), not a divergence). With tau held over the
period (zero-order hold), one period maps x2~ to about (I - h M^-1 K) x2~: stable only while
every eigenvalue of h M^-1 K lies below 2, at every q of the run. For one joint, or a diagonal
M, that is h (k2 + phi2) / M_jj < 2 per joint; the coupling of M makes the largest eigenvalue
larger than the largest h K_jj / M_jj, so the rule takes the eigenvalues over sampled states of
the reference's range. The outer loop, x1~' = -(k1 x1~ + phi1 sig^gamma(x1~)) through alpha1
per joint, sampled at h, needs h (k1 + phi1) < 2 on each joint in the same way.
"""
import numpy as np

VELOCITY_BOUND = 2.0  # every eigenvalue of h M^-1 K below this
POSITION_BOUND = 2.0  # h (k1 + phi1) below this


def velocity_loop_mode(gain, mass_matrix, period):
    """
    Return (the largest eigenvalue of h M^-1 K, its mode) for K = diag(`gain`) at one M.

    The mode is the velocity error that grows first, scaled to a largest entry of 1; its large
    entries name the joints to change.
    """
    root = np.sqrt(np.asarray(gain, dtype=float))
    symmetric = period * root[:, None] * np.linalg.inv(mass_matrix) * root[None, :]
    values, vectors = np.linalg.eigh(0.5 * (symmetric + symmetric.T))
    mode = np.abs(vectors[:, -1] / np.where(root > 0, root, 1.0))
    return float(values[-1]), mode / mode.max()


def velocity_loop_radius(gain, mass_matrices, period):
    """Return (the largest eigenvalue of h M^-1 K over `mass_matrices`, its mode)."""
    return max((velocity_loop_mode(gain, m, period) for m in mass_matrices),
               key=lambda pair: pair[0])


def position_loop_number(k1, phi1, period, n):
    """Return h (k1 + phi1) per joint."""
    return period * (np.broadcast_to(np.asarray(k1, dtype=float), (n,))
                     + np.broadcast_to(np.asarray(phi1, dtype=float), (n,)))


def broken_loops(k1, k2, phi1, phi2, mass_matrices, period):
    """
    Return [(joint index, loop, number, bound)] of each joint whose loop breaks the rule.

    loop 'velocity': number is the largest eigenvalue of h M^-1 K, for each joint that carries
    at least half of the growing mode; loop 'position': number is h (k1 + phi1).
    """
    n = len(mass_matrices[0])
    gain = np.broadcast_to(np.asarray(k2, dtype=float) + np.asarray(phi2, dtype=float), (n,))
    radius, mode = velocity_loop_radius(gain, mass_matrices, period)
    out = []
    if not radius < VELOCITY_BOUND:
        out += [(j, 'velocity', radius, VELOCITY_BOUND) for j in range(n) if mode[j] >= 0.5]
    position = position_loop_number(k1, phi1, period, n)
    out += [(j, 'position', float(position[j]), POSITION_BOUND) for j in range(n)
            if not position[j] < POSITION_BOUND]
    return out

"""What the closed-form arm models share: their 2x2 solve and their RK4 into given outputs."""
from arm_ftc.core.compiled import inline


@inline
def solve_2x2(m11, m12, m22, r1, r2):
    """Return x of [[m11, m12], [m12, m22]] x = (r1, r2), by Cramer's rule (floats or arrays)."""
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@inline
def write_state(q, qd, q_out, qd_out):
    """Copy a state into the caller's arrays (a kernel returning arrays pays to box them)."""
    for i in range(q_out.size):
        q_out.flat[i] = q.flat[i]
        qd_out.flat[i] = qd.flat[i]

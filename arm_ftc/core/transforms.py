"""
The transforms of a URDF arm's movable joints, from their positions: what /tf carries.

Plain floats and tuples, no numpy or Pinocchio: `UrdfArm` builds a `JointTransforms` of its
joints' constants (core.models.urdf), and the recorder's bag writer process, which imports
neither, gets the same object pickled and computes /tf from joint_states there.
"""
import math


class JointTransforms:
    """
    Each movable joint's transform at given positions: a list of (x, y, z, qx, qy, qz, qw).

    From the URDF's joint origin T_o and axis u, as robot_state_publisher: T_o Rot(u, q) for a
    revolute joint, T_o Trans(u q) for a prismatic one. The quaternion is q_o (cos q/2,
    sin q/2 u), written as cos(q/2) q_o + sin(q/2) (w_o u + v_o x u, -v_o . u) with the
    constants precomputed (test/test_urdf_joints.py checks it against Pinocchio's forward
    kinematics). A loop of float arithmetic: on a few joints it costs less than the numpy calls
    of the same sums.

    `rows`, one per joint: (index of its position, half its turn per unit: 0.5, or 0.0 if
    prismatic, origin x y z, slide per unit x y z (0 if revolute), q_o x y z w, then
    w_o u + v_o x u and -v_o . u), all floats but the index.
    """

    def __init__(self, rows):
        self.rows = tuple((int(i), *map(float, rest)) for i, *rest in rows)

    def __call__(self, positions):
        """Return the transforms at `positions` (indexed as the rows' first entries)."""
        out = []
        for (i, turn, ox, oy, oz, sx, sy, sz, q0, q1, q2, q3, u0, u1, u2, u3) in self.rows:
            value = float(positions[i])
            half = value * turn
            c, s = math.cos(half), math.sin(half)
            out.append((ox + sx * value, oy + sy * value, oz + sz * value,
                        c * q0 + s * u0, c * q1 + s * u1, c * q2 + s * u2, c * q3 + s * u3))
        return out

    def __len__(self):
        return len(self.rows)

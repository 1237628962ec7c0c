"""
Random serial arms as URDF text, for the tests of the defaults derived from a model.

`random_arm(seed)` writes a chain of 2 to 7 joints with random link lengths, masses and inertias
(each a solid box, so the tensor is physical), a light distal link or two, joint axes along x, y
or z, and, with `prismatic`, one prismatic joint. Each joint has URDF limits as a vendor would
write them: a position range, a velocity limit, and an effort limit sized for the arm (about
three times the largest gravity torque the links beyond it can load it with, as a real drive is).
"""
import numpy as np

AXES = ('1 0 0', '0 1 0', '0 0 1')
GRAVITY = 9.81


def box_inertia(mass, x, y, z):
    """Return (ixx, iyy, izz) of a solid box of size x, y, z about its centre."""
    return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0,
            mass * (x * x + y * y) / 12.0)


def random_arm(seed, joints=None, prismatic=None, light_tip=True):
    """
    Return (urdf text, info) of a random serial arm; info has 'joints', 'types', 'masses'.

    `joints` (2..7) and `prismatic` (the index of the prismatic joint, or False for none) are
    drawn from `seed` when not given.
    """
    rng = np.random.default_rng(seed)
    n = int(joints if joints is not None else rng.integers(2, 8))
    if prismatic is None:
        prismatic = int(rng.integers(0, n)) if rng.random() < 0.6 else False
    lengths = rng.uniform(0.05, 0.6, n)
    masses = np.exp(rng.uniform(np.log(0.3), np.log(10.0), n))
    if light_tip:
        masses[-1] = rng.uniform(0.02, 0.2)
        if n > 3:
            masses[-2] = min(masses[-2], rng.uniform(0.1, 0.6))
    types = ['prismatic' if j is not False and j == prismatic else 'revolute'
             for j in range(n)] if prismatic is not False else ['revolute'] * n
    # The largest gravity torque on joint j: every link beyond it at its farthest reach.
    reach = np.cumsum(lengths[::-1])[::-1]
    lever = [reach[j] if types[j] == 'revolute' else 1.0 for j in range(n)]
    effort = [3.0 * GRAVITY * float(np.sum(masses[j:])) * lever[j] + 5.0 for j in range(n)]
    lines = ['<?xml version="1.0"?>', f'<robot name="random_{seed}">', '  <link name="base"/>']
    parent = 'base'
    offset = 0.1
    for j in range(n):
        axis = AXES[2] if j == 0 else AXES[int(rng.integers(0, 3))]
        if types[j] == 'revolute':
            lower, upper = -rng.uniform(0.6, 3.0), rng.uniform(0.6, 3.0)
            velocity = rng.uniform(2.0, 6.0)
        else:
            lower, upper = -rng.uniform(0.05, 0.2), rng.uniform(0.1, 0.4)
            velocity = rng.uniform(0.5, 1.5)
        child = f'link{j + 1}'
        lines += [f'  <joint name="joint{j + 1}" type="{types[j]}">',
                  f'    <parent link="{parent}"/>', f'    <child link="{child}"/>',
                  f'    <origin xyz="{offset:.6g} 0 0" rpy="0 0 0"/>',
                  f'    <axis xyz="{axis}"/>',
                  f'    <limit lower="{lower:.6g}" upper="{upper:.6g}" effort="{effort[j]:.6g}" '
                  f'velocity="{velocity:.6g}"/>', '  </joint>']
        length, mass = lengths[j], masses[j]
        width = rng.uniform(0.02, 0.1)
        ixx, iyy, izz = box_inertia(mass, length, width, width)
        com = rng.uniform(0.3, 0.7) * length
        lines += [f'  <link name="{child}">', '    <inertial>',
                  f'      <origin xyz="{com:.6g} {rng.uniform(-0.01, 0.01):.6g} 0" rpy="0 0 0"/>',
                  f'      <mass value="{mass:.6g}"/>',
                  f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" '
                  f'izz="{izz:.6g}"/>', '    </inertial>', '  </link>']
        parent, offset = child, length
    lines += ['  <joint name="tip" type="fixed">', f'    <parent link="{parent}"/>',
              '    <child link="tip_link"/>', f'    <origin xyz="{offset:.6g} 0 0"/>',
              '  </joint>', '  <link name="tip_link"/>', '</robot>']
    info = {'joints': n, 'types': types, 'masses': masses.tolist()}
    return '\n'.join(lines) + '\n', info


def write_arm(directory, seed, **options):
    """Write random_arm(seed) to directory/random_SEED.urdf; return (path, info)."""
    text, info = random_arm(seed, **options)
    path = directory / f'random_{seed}.urdf'
    path.write_text(text)
    return path, info

"""Arms written for the tests: random serial chains, a gripper with a mimic joint, a xacro."""
import numpy as np

LIMIT = '<limit lower="-3.0" upper="3.0" effort="100" velocity="10"/>'


def link(name, mass=1.0, inertia=(0.01, 0.01, 0.01), com=(0.0, 0.0, 0.1)):
    ixx, iyy, izz = inertia
    return (f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}" '
            f'rpy="0 0 0"/><mass value="{mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" '
            f'iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>')


def joint(name, parent, child, kind='revolute', xyz=(0.0, 0.0, 0.3), rpy=(0.0, 0.0, 0.0),
          axis=(0.0, 0.0, 1.0), extra=''):
    limit = LIMIT if kind in ('revolute', 'prismatic') else ''
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" '
            f'rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f'{limit}{extra}</joint>')


def robot(*elements, name='arm'):
    return f'<?xml version="1.0"?><robot name="{name}">' + ''.join(elements) + '</robot>'


def two_joints(**changes):
    """Return a two-joint arm; `changes` replace its elements: link1=..., joint2=..., and so on."""
    parts = {'base': '<link name="base"/>',
             'joint1': joint('joint1', 'base', 'link1'),
             'link1': link('link1'),
             'joint2': joint('joint2', 'link1', 'link2', axis=(0, 1, 0)),
             'link2': link('link2')}
    parts.update(changes)
    return robot(*[part for part in parts.values() if part])


def random_chain(seed, joints=None, prismatic=True, continuous=True):
    """
    Return a random serial chain of 2 to 7 joints with random masses, lengths, inertias and axes.

    The last link is light (a hundredth of the others' mass); one joint is prismatic and one
    continuous when asked; a fixed tool link ends the chain.
    """
    rng = np.random.default_rng(seed)
    n = joints or int(rng.integers(2, 8))
    kinds = ['revolute'] * n
    if prismatic:
        kinds[int(rng.integers(1, n))] = 'prismatic'
    if continuous:
        kinds[0] = 'continuous'
    parts = ['<link name="base_link"/>']
    parent = 'base_link'
    for j in range(n):
        mass = float(rng.uniform(0.5, 5.0)) * (0.01 if j == n - 1 else 1.0)
        moments = np.sort(rng.uniform(0.2, 1.0, 3)) * mass * 0.02
        moments[2] = min(moments[2], moments[0] + moments[1])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        xyz = rng.uniform(-0.3, 0.3, 3) + np.array([0, 0, 0.2])
        rpy = rng.uniform(-1.0, 1.0, 3)
        child = f'link{j + 1}'
        parts.append(joint(f'joint{j + 1}', parent, child, kinds[j], tuple(xyz), tuple(rpy),
                           tuple(axis)))
        parts.append(link(child, mass, tuple(moments), tuple(rng.uniform(-0.1, 0.1, 3))))
        parent = child
    parts.append(joint('tool', parent, 'tool0', 'fixed', (0.0, 0.0, 0.1)))
    parts.append('<link name="tool0"/>')
    return robot(*parts, name=f'random{seed}')


def gripper(multiplier=-1.0, offset=0.01):
    """Return a two-joint arm with a two-finger gripper: finger 2 mimics finger 1 (prismatic)."""
    return robot(
        '<link name="base"/>',
        joint('joint1', 'base', 'link1'), link('link1', 2.0),
        joint('joint2', 'link1', 'link2', axis=(0, 1, 0)), link('link2', 1.5),
        joint('wrist', 'link2', 'hand', 'fixed', (0.0, 0.0, 0.3)), link('hand', 0.5),
        joint('finger1', 'hand', 'finger1', 'prismatic', (0.0, 0.02, 0.05), axis=(0, 1, 0)),
        link('finger1', 0.1, (1e-4, 1e-4, 1e-4)),
        joint('finger2', 'hand', 'finger2', 'prismatic', (0.0, -0.02, 0.05), axis=(0, 1, 0),
              extra=f'<mimic joint="finger1" multiplier="{multiplier}" offset="{offset}"/>'),
        link('finger2', 0.1, (1e-4, 1e-4, 1e-4)),
        name='gripper')


XACRO = """<?xml version="1.0"?>
<robot name="xacro_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="links" default="3"/>
  <xacro:arg name="mass" default="2.0"/>
  <xacro:property name="length" value="0.4"/>
  <xacro:property name="m" value="$(arg mass)"/>
  <xacro:macro name="segment" params="index parent axis">
    <joint name="joint${index}" type="revolute">
      <parent link="${parent}"/>
      <child link="link${index}"/>
      <origin xyz="0 0 ${length}" rpy="0 0 0"/>
      <axis xyz="${axis}"/>
      <limit lower="-3" upper="3" effort="50" velocity="5"/>
    </joint>
    <link name="link${index}">
      <inertial>
        <origin xyz="0 0 ${length / 2}" rpy="0 0 0"/>
        <mass value="${m}"/>
        <inertia ixx="${m * length ** 2 / 12}" ixy="0" ixz="0" iyy="${m * length ** 2 / 12}"
                 iyz="0" izz="${m * 0.01}"/>
      </inertial>
    </link>
  </xacro:macro>
  <link name="base_link"/>
  <xacro:segment index="1" parent="base_link" axis="0 0 1"/>
  <xacro:segment index="2" parent="link1" axis="0 1 0"/>
  <xacro:if value="${$(arg links) >= 3}">
    <xacro:segment index="3" parent="link2" axis="0 1 0"/>
  </xacro:if>
</robot>
"""

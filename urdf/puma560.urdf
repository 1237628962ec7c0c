<?xml version="1.0"?>
<!--
  The PUMA 560, all six joints: the parameters of Armstrong, Khatib and Burdick (1986) as
  tabulated in Corke's Robotics Toolbox (standard DH, theta_i = q_i, no offsets), the numbers of
  arm_ftc/core/models/puma560.py and test/rigid_body_reference.py.

  DH table (a, d, alpha):  1 (0, 0, pi/2)   2 (0.4318, 0, 0)   3 (0.0203, 0.15005, -pi/2)
                           4 (0, 0.4318, pi/2)   5 (0, 0, -pi/2)   6 (0, 0, 0)

  URDF moves a joint after its origin, DH before its offset, so link i's frame here is DH frame
  i-1 turned by q_i about its z: joint i+1's origin in link i is Tz(d_i) Tx(a_i) Rx(alpha_i),
  i.e. xyz = (a_i, 0, d_i), rpy = (alpha_i, 0, 0). Link i's inertial frame is DH frame i
  displaced to the centre of mass: xyz = (a_i, 0, d_i) + Rx(alpha_i) r_i, rpy = (alpha_i, 0, 0),
  with Corke's r_i and principal inertias I_i (about the centre of mass, in DH frame i).

  Link 1 has 0.35 kg m^2 about joint 1 (Corke's I = [0 0.35 0], about its y axis, which is
  joint 1's) and no mass. A URDF's inertial needs a mass > 0 (arm_ftc.core.models.urdf_text),
  so link 1 is a flat disc normal to joint 1, moments (0.175, 0.35, 0.175), of 1e-300 kg at the
  origin: neither the mass (on the vertical axis of joint 1) nor the other moments act on any
  torque, and the values are bit for bit those of Corke's. Link 3's principal moments (0.066,
  0.086, 0.0125) break the triangle inequality (0.066 + 0.0125 < 0.086), which no mass
  distribution does: they are kept as published, and the reader says so in a warning (M(q)
  stays positive definite). Motor inertia (Jm G^2: 0.784, 2.325, 0.577, 0.191, 0.171,
  0.194 kg m^2) has no URDF field; it is the parameter urdf.armature. Gravity acts along -z of base_link.

  The limits are not the PUMA's (Corke's qlim is -160..160, -225..45, -45..225, -110..170,
  -100..100, -266..266 deg): the dynamics does not use them, and the examples' references go
  beyond them; plant.position_limit_lower/upper set a run's hard stops.
  The fixed joint "tool0" marks a point 0.1 m out along z6 from the wrist centre, so that a
  drawing shows the wrist's turns; it has no mass.
-->
<robot name="puma560">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <mass value="1e-300"/>
      <inertia ixx="0.175" ixy="0" ixz="0" iyy="0.35" iyz="0" izz="0.175"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.068 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0 0.070 0.16415" rpy="-1.5707963267948966 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0" iyy="0.086" iyz="0" izz="0.0125"/>
    </inertial>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.4508" rpy="1.5707963267948966 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="1.8e-3" ixy="0" ixz="0" iyy="1.3e-3" iyz="0" izz="1.8e-3"/>
    </inertial>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.3e-3" ixy="0" ixz="0" iyy="0.4e-3" iyz="0" izz="0.3e-3"/>
    </inertial>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.15e-3" ixy="0" ixz="0" iyy="0.15e-3" iyz="0" izz="0.04e-3"/>
    </inertial>
  </link>

  <joint name="tool0" type="fixed">
    <parent link="link6"/>
    <child link="tool0_link"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
  </joint>

  <link name="tool0_link"/>
</robot>

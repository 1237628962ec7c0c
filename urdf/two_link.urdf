<?xml version="1.0"?>
<!--
  The two-link arm of Example 1 of Meng, Zhao and Yu (J. Franklin Inst. 2019), written from the
  numbers of arm_ftc/core/models/two_link.py: I1 = 0.52, I2 = 0.41 kg m^2 (about the centres of
  mass, normal to the plane), m1 = 1.6, m2 = 1.7 kg, L1 = 2.0, L2 = 1.8 m, Lc1 = 1.1, Lc2 = 1.2 m.
  Both joints turn about z, so with gravity along -z (urdf.gravity's default) the arm moves in
  the horizontal plane and G = 0, as in the paper. Each link is a slender rod along its x axis:
  only izz enters the planar dynamics; ixx and iyy only make the tensor a physical one.
  The fixed joint "tip" marks the end of link 2 (L2), for drawing; it has no mass.
-->
<robot name="two_link">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1.1 0 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.52" iyz="0" izz="0.52"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="2.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1.2 0 0" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.41" iyz="0" izz="0.41"/>
    </inertial>
  </link>

  <joint name="tip" type="fixed">
    <parent link="link2"/>
    <child link="tip_link"/>
    <origin xyz="1.8 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip_link"/>
</robot>

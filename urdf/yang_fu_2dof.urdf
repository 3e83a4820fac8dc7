<?xml version="1.0"?>
<!--
  Two-link flexible-joint arm of Yang & Fu (1998), used in Taghirad & Shaterian (2005).
  Vertical x-z plane, both joints revolute about the horizontal y axis, gravity along -z.
  Point masses m1 = m2 = 1 kg at the link ends, l1 = l2 = 1 m, zero rotational inertia.
  Zero configuration: q = (0, 0) is both links hanging straight down; q2 is the
  angle of link 2 relative to link 1.
  Spring and motor parameters: yang_fu_2dof.toml.
-->
<robot name="yang_fu_2dof">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="1.0"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="1.0"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!--
  Single flexible link of Taghirad & Shaterian (2005), Spong model.
  A point mass m = 1 kg at distance L = 1 m from a revolute joint about the
  horizontal y axis; gravity along -z.  q = 0 hangs straight down, so the
  gravity torque is g(q) = m g L sin(q) = 9.8 sin(q) and M(q) = m L^2 = 1 kg m^2.
  The rotational inertia about the centre of mass is exactly zero (a point mass).
  Spring and motor parameters: spong_1dof.toml.
-->
<robot name="spong_1dof">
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
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>

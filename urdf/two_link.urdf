<?xml version="1.0"?>
<!--
  The dual-axis arm of Wu, Cen & Ho, Appl. Sci. 2022, 12, 9605, Table 1: a planar two-link
  arm in a vertical plane. q1 is measured from the horizontal (link 1 along +x at q = 0),
  q2 relative to link 1, both positive upward: each joint turns about -y, so a positive
  angle lifts the link towards +z, against gravity (0, 0, -9.81). Each link's centre of
  mass lies on its axis at lc; its inertia about the centre of mass and the joint axis is
  I (iyy; ixx and izz do not act in the plane and are set equal to it). The joint names
  are the ones every bag and gains file uses.
    m1 = 2.0 kg, l1 = 0.35 m, lc1 = 0.175 m, I1 = 61.25e-3 kg m^2
    m2 = 0.85 kg, l2 = 0.31 m, lc2 = 0.155 m, I2 = 20.42e-3 kg m^2
-->
<robot name="two_link">
  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="100" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.06125" ixy="0" ixz="0" iyy="0.06125" iyz="0" izz="0.06125"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.03 0.03"/></geometry>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="100" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.155 0 0" rpy="0 0 0"/>
      <mass value="0.85"/>
      <inertia ixx="0.02042" ixy="0" ixz="0" iyy="0.02042" iyz="0" izz="0.02042"/>
    </inertial>
    <visual>
      <origin xyz="0.155 0 0" rpy="0 0 0"/>
      <geometry><box size="0.31 0.025 0.025"/></geometry>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.31 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>

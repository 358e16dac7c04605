<?xml version="1.0"?>
<!--
  A toy arm for joint vectors of any length (docs/arms.md): the paper's planar two-link arm
  (urdf/two_link.urdf, Table 1 of Wu, Cen & Ho 2022) with a third, lighter link on its end.
  All three joints turn about -y, in the vertical plane (gravity (0, 0, -9.81)): q1 from the
  horizontal, q2 and q3 relative to the link before, positive upward. Each link's centre of
  mass lies on its axis; its inertia about the centre of mass is I (ixx = iyy = izz).
    m1 = 2.0 kg, l1 = 0.35 m, lc1 = 0.175 m, I1 = 61.25e-3 kg m^2
    m2 = 0.85 kg, l2 = 0.31 m, lc2 = 0.155 m, I2 = 20.42e-3 kg m^2
    m3 = 0.5 kg, l3 = 0.25 m, lc3 = 0.125 m, I3 = 10.0e-3 kg m^2
-->
<robot name="three_link">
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

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.31 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="100" velocity="10"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.02 0.02"/></geometry>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>

<?xml version="1.0"?>
<robot name="two_link_planar">
  <material name="grey">
    <color rgba="0.6 0.6 0.65 1" />
  </material>
  <material name="orange">
    <color rgba="0.95 0.5 0.1 1" />
  </material>
  <link name="base_link">
    <visual>
      <geometry>
        <cylinder radius="0.05" length="0.1" />
      </geometry>
      <material name="grey" />
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0" />
      <mass value="10" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.57079632679 0" />
      <geometry>
        <cylinder radius="0.04" length="1" />
      </geometry>
      <material name="grey" />
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.08" />
      </geometry>
      <material name="orange" />
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link" />
    <child link="link1" />
    <origin xyz="0 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit effort="300" velocity="20" lower="-3.14159265359" upper="3.14159265359" />
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0" />
      <mass value="10" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.57079632679 0" />
      <geometry>
        <cylinder radius="0.04" length="1" />
      </geometry>
      <material name="grey" />
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.08" />
      </geometry>
      <material name="orange" />
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="1 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit effort="300" velocity="20" lower="-3.14159265359" upper="3.14159265359" />
  </joint>
  <link name="tip" />
  <joint name="tip_joint" type="fixed">
    <parent link="link2" />
    <child link="tip" />
    <origin xyz="1 0 0" rpy="0 0 0" />
  </joint>
</robot>

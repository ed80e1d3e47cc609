<?xml version="1.0"?>
<robot name="rvas">
  <material name="body"><color rgba="0.85 0.55 0.1 1"/></material>
  <material name="arm"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="tire"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="hub"><color rgba="0.7 0.7 0.75 1"/></material>
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="833.4"/>
      <inertia ixx="289.8" ixy="0" ixz="0" iyy="915" iyz="0" izz="915"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><box size="2 0.9 0.45"/></geometry><material name="body"/></visual>
    <visual><origin xyz="0.9 0 0.135"/><geometry><box size="0.2 0.72 0.18"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><box size="2 0.9 0.45"/></geometry></collision>
  </link>
  <link name="arm_FL">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -0.785398163 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_FL" type="revolute">
    <parent link="chassis"/><child link="arm_FL"/>
    <origin xyz="0.821 0.66 0" rpy="0 0.785398163 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_FL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_FL" type="continuous">
    <parent link="arm_FL"/><child link="wheel_FL"/>
    <origin xyz="0.351 0 0" rpy="0 -0.785398163 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_FR">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -0.785398163 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_FR" type="revolute">
    <parent link="chassis"/><child link="arm_FR"/>
    <origin xyz="0.821 -0.66 0" rpy="0 0.785398163 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_FR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_FR" type="continuous">
    <parent link="arm_FR"/><child link="wheel_FR"/>
    <origin xyz="0.351 0 0" rpy="0 -0.785398163 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_ML">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -2.35619449 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_ML" type="revolute">
    <parent link="chassis"/><child link="arm_ML"/>
    <origin xyz="0.423 0.66 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_ML">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_ML" type="continuous">
    <parent link="arm_ML"/><child link="wheel_ML"/>
    <origin xyz="0.351 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_MR">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -2.35619449 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_MR" type="revolute">
    <parent link="chassis"/><child link="arm_MR"/>
    <origin xyz="0.423 -0.66 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_MR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_MR" type="continuous">
    <parent link="arm_MR"/><child link="wheel_MR"/>
    <origin xyz="0.351 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_RL">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -2.35619449 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_RL" type="revolute">
    <parent link="chassis"/><child link="arm_RL"/>
    <origin xyz="-0.497 0.66 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_RL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_RL" type="continuous">
    <parent link="arm_RL"/><child link="wheel_RL"/>
    <origin xyz="0.351 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_RR">
    <inertial>
      <origin xyz="0.1755 0 0" rpy="0 -2.35619449 0"/>
      <mass value="61.2"/>
      <inertia ixx="0.702" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>
    </inertial>
    <visual><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.351"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.1755 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.04212" length="0.26325"/></geometry></collision>
  </link>
  <joint name="arm_joint_RR" type="revolute">
    <parent link="chassis"/><child link="arm_RR"/>
    <origin xyz="-0.497 -0.66 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_RR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="44.83"/>
      <inertia ixx="1.14" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.14"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.31" length="0.25"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.496 0.2625 0.0465"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_RR" type="continuous">
    <parent link="arm_RR"/><child link="wheel_RR"/>
    <origin xyz="0.351 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>

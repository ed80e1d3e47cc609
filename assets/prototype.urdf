<?xml version="1.0"?>
<robot name="prototype">
  <material name="body"><color rgba="0.85 0.55 0.1 1"/></material>
  <material name="arm"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="tire"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="hub"><color rgba="0.7 0.7 0.75 1"/></material>
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00130833333" ixy="0" ixz="0" iyy="0.0051" iyz="0" izz="0.00580833333"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.24 0.11 0.06"/></geometry><material name="body"/></visual>
    <visual><origin xyz="0.108 0 0.018"/><geometry><box size="0.024 0.088 0.024"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.24 0.11 0.06"/></geometry></collision>
  </link>
  <link name="arm_FL">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -0.785398163 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_FL" type="revolute">
    <parent link="chassis"/><child link="arm_FL"/>
    <origin xyz="0.085 0.068 0" rpy="0 0.785398163 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_FL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_FL" type="continuous">
    <parent link="arm_FL"/><child link="wheel_FL"/>
    <origin xyz="0.036 0 0" rpy="0 -0.785398163 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_FR">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -0.785398163 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_FR" type="revolute">
    <parent link="chassis"/><child link="arm_FR"/>
    <origin xyz="0.085 -0.068 0" rpy="0 0.785398163 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_FR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_FR" type="continuous">
    <parent link="arm_FR"/><child link="wheel_FR"/>
    <origin xyz="0.036 0 0" rpy="0 -0.785398163 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_ML">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -2.35619449 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_ML" type="revolute">
    <parent link="chassis"/><child link="arm_ML"/>
    <origin xyz="0.044 0.068 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_ML">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_ML" type="continuous">
    <parent link="arm_ML"/><child link="wheel_ML"/>
    <origin xyz="0.036 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_MR">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -2.35619449 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_MR" type="revolute">
    <parent link="chassis"/><child link="arm_MR"/>
    <origin xyz="0.044 -0.068 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_MR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_MR" type="continuous">
    <parent link="arm_MR"/><child link="wheel_MR"/>
    <origin xyz="0.036 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_RL">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -2.35619449 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_RL" type="revolute">
    <parent link="chassis"/><child link="arm_RL"/>
    <origin xyz="-0.051 0.068 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_RL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_RL" type="continuous">
    <parent link="arm_RL"/><child link="wheel_RL"/>
    <origin xyz="0.036 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="arm_RR">
    <inertial>
      <origin xyz="0.018 0 0" rpy="0 -2.35619449 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-07" ixy="0" ixz="0" iyy="2.2e-06" iyz="0" izz="2.2e-06"/>
    </inertial>
    <visual><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.036"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0.018 0 0" rpy="0 1.57079633 0"/><geometry><cylinder radius="0.00432" length="0.027"/></geometry></collision>
  </link>
  <joint name="arm_joint_RR" type="revolute">
    <parent link="chassis"/><child link="arm_RR"/>
    <origin xyz="-0.051 -0.068 0" rpy="0 2.35619449 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="0" velocity="100"/>
  </joint>
  <link name="wheel_RR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.144"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.638e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.57079633 0 0"/><geometry><cylinder radius="0.032" length="0.026"/></geometry><material name="tire"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.0512 0.0273 0.0048"/></geometry><material name="hub"/></visual>
  </link>
  <joint name="wheel_joint_RR" type="continuous">
    <parent link="arm_RR"/><child link="wheel_RR"/>
    <origin xyz="0.036 0 0" rpy="0 -2.35619449 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>

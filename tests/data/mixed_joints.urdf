<?xml version="1.0"?>
<!-- A test arm with every joint type skyscale accepts (continuous, prismatic,
     revolute about a skew axis), rotated joint origins and rotated inertial
     frames, hung under a UAV body through a fixed joint. Numbers are arbitrary. -->
<robot name="mixed_joints">
  <link name="uav">
    <inertial>
      <origin xyz="0.01 -0.02 0.03" rpy="0.1 0.2 0.3"/>
      <mass value="1.2"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.0005" izz="0.04"/>
    </inertial>
  </link>
  <link name="mount">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <link name="turntable">
    <inertial>
      <origin xyz="0.01 0.02 -0.03" rpy="0.3 -0.2 0.1"/>
      <mass value="0.2"/>
      <inertia ixx="2e-4" ixy="1e-5" ixz="-2e-5" iyy="3e-4" iyz="1e-5" izz="4e-4"/>
    </inertial>
  </link>
  <link name="slider">
    <inertial>
      <origin xyz="0.05 -0.01 0.0" rpy="0 0.4 0"/>
      <mass value="0.15"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2.5e-4"/>
    </inertial>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0.0 0.0 -0.06" rpy="-0.2 0.1 0.5"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-4" ixy="2e-6" ixz="0" iyy="1.5e-4" iyz="0" izz="3e-5"/>
    </inertial>
  </link>
  <link name="hand"/>
  <joint name="mount_joint" type="fixed">
    <parent link="uav"/><child link="mount"/>
    <origin xyz="0.02 0.01 -0.08" rpy="0.05 -0.1 0.2"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="mount"/><child link="turntable"/>
    <origin xyz="0 0 -0.02" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="turntable"/><child link="slider"/>
    <origin xyz="0.03 0 -0.05" rpy="0.2 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.05" upper="0.1" effort="10" velocity="0.5"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="slider"/><child link="forearm"/>
    <origin xyz="0.1 0 0" rpy="0 0.3 -0.4"/>
    <axis xyz="0.6 0.8 0"/>
    <limit lower="-2" upper="2" effort="2" velocity="5"/>
  </joint>
  <joint name="hand_joint" type="fixed">
    <parent link="forearm"/><child link="hand"/>
    <origin xyz="0.01 0.0 -0.12" rpy="0.1 0.2 0.3"/>
  </joint>
</robot>

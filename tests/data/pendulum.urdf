<?xml version="1.0"?>
<!-- A one-joint arm: the BAM authors' XL330 pendulum bench as skyscale sees
     it (shared/data/bam-xl330: a 0.10 m arm, zero hanging down). The arm's
     own mass is not in their logs: a light 20 g bar stands in for it. The
     payload sits at the tool frame, 0.10 m down the arm. -->
<robot name="pendulum">
  <link name="mount">
    <inertial>
      <mass value="0.02"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <link name="bar">
    <inertial>
      <origin xyz="0 0 -0.05"/>
      <mass value="0.02"/>
      <inertia ixx="1.7e-5" ixy="0" ixz="0" iyy="1.7e-5" iyz="0" izz="1e-7"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="joint1" type="revolute">
    <parent link="mount"/>
    <child link="bar"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.52" velocity="10.8" lower="-3.14159" upper="3.14159"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="bar"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.1"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!-- A spatial 3-DOF arm whose elbow actuator has failed: a fixed flange, decimal joint
     origins as real files have them, rotated inertial frames, damping and friction. -->
<robot name="arm3-failed elbow">
  <link name="world"/>
  <link name="base">
    <inertial><origin xyz="0 0 0.05"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial>
  </link>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.2"/></joint>
  <link name="shoulder_link">
    <inertial><origin xyz="0.0 0.02 0.08" rpy="0.1 0 0"/><mass value="1.2"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.005" iyz="0.0001" izz="0.003"/></inertial>
  </link>
  <joint name="shoulder_yaw" type="continuous"><parent link="base"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0.01"/></joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.15 0 0.01" rpy="0 0.05 0"/><mass value="0.9"/>
      <inertia ixx="0.001" ixy="0" ixz="0.0001" iyy="0.008" iyz="0" izz="0.008"/></inertial>
  </link>
  <joint name="shoulder_pitch" type="revolute"><parent link="shoulder_link"/><child link="upper_arm"/>
    <origin xyz="0 0.03 0.1" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="3"/></joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed"><parent link="upper_arm"/><child link="flange"/>
    <origin xyz="0.3 0 0" rpy="0 0 -0.3"/></joint>
  <link name="forearm">
    <inertial><origin xyz="0.12 0 0" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
  </link>
  <joint name="elbow" type="revolute"><parent link="flange"/><child link="forearm"/>
    <origin xyz="0.0 0 0" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="3"/>
    <dynamics damping="0.02"/></joint>
</robot>

<?xml version="1.0"?>
<!-- A planar 2-link arm (gravity along −z, joints about y) with joint limits, used directly
     as a URDF: underact derive planar_urdf_arm.urdf, passive joint wrist. -->
<robot name="planar-arm">
  <link name="world"/>
  <link name="upper">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.6"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0002"/></inertial>
  </link>
  <joint name="shoulder" type="revolute"><parent link="world"/><child link="upper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="5" velocity="4"/></joint>
  <link name="lower">
    <inertial><origin xyz="0 0 0.12"/><mass value="0.3"/>
      <inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="wrist" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="0" velocity="4"/>
    <dynamics damping="0.01" friction="0.0"/></joint>
</robot>

<?xml version="1.0"?>
<!-- A rotary (Furuta-type) pendulum as a URDF a vendor would ship: vertical motor axis, a
     horizontal arm, a passive pendulum at its end on a decimal-rotated joint (pivot = 0: upright). No set points:
     pass the passive joint on the command line (or wrap it in a TOML file). -->
<robot name="rotary pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.1 0 0"/><mass value="0.3"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="motor" type="ball"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <dynamics damping="0.002"/></joint>
  <link name="pendulum">
    <inertial><origin xyz="-0.12 0 0" rpy="0 0 0"/><mass value="0.1"/>
      <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
  </link>
  <joint name="pivot" type="continuous"><parent link="arm"/><child link="pendulum"/>
    <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/></joint>
</robot>

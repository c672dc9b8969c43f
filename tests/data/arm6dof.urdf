<?xml version="1.0"?>
<!-- A 6-DOF industrial-style arm (UR5-like geometry), not a chain of universal joints. -->
<robot name="arm6">
  <link name="base_link"/>
  <link name="shoulder"><collision><geometry><cylinder radius="0.06" length="0.1"/></geometry></collision></link>
  <link name="upper_arm"><collision><geometry><cylinder radius="0.05" length="0.4"/></geometry></collision></link>
  <link name="forearm"><collision><geometry><cylinder radius="0.04" length="0.39"/></geometry></collision></link>
  <link name="wrist_1"/><link name="wrist_2"/><link name="wrist_3"/>
  <link name="tip"/>
  <joint name="shoulder_pan" type="revolute"><parent link="base_link"/><child link="shoulder"/>
    <origin xyz="0 0 0.089" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="150" velocity="3"/></joint>
  <joint name="shoulder_lift" type="revolute"><parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0.136 0" rpy="0 1.5708 0"/><axis xyz="0 1 0"/><limit lower="-3.1" upper="3.1" effort="150" velocity="3"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0 -0.12 0.425" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3.1" upper="3.1" effort="150" velocity="3"/></joint>
  <joint name="wrist_1_joint" type="revolute"><parent link="forearm"/><child link="wrist_1"/>
    <origin xyz="0 0 0.392" rpy="0 1.5708 0"/><axis xyz="0 1 0"/><limit lower="-3.1" upper="3.1" effort="28" velocity="3"/></joint>
  <joint name="wrist_2_joint" type="revolute"><parent link="wrist_1"/><child link="wrist_2"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="28" velocity="3"/></joint>
  <joint name="wrist_3_joint" type="revolute"><parent link="wrist_2"/><child link="wrist_3"/>
    <origin xyz="0 0 0.095" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3.1" upper="3.1" effort="28" velocity="3"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="wrist_3"/><child link="tip"/><origin xyz="0 0.082 0" rpy="0 0 0"/></joint>
</robot>

<?xml version="1.0"?>
<!-- A chain with every supported joint type, axes off the coordinate axes (one given unnormalised) and
     tilted origins: revolute, prismatic, continuous, fixed, revolute, fixed. -->
<robot name="mixed_axes">
  <link name="base"/>
  <link name="a"/>
  <link name="b"/>
  <link name="c"/>
  <link name="d"/>
  <link name="e"/>
  <link name="tip"/>

  <joint name="j_rev" type="revolute">
    <parent link="base"/>
    <child link="a"/>
    <origin xyz="0.02 -0.01 0.15" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0.267261 0.534522 0.801784"/>
    <limit lower="-3" upper="3" effort="20" velocity="1"/>
  </joint>
  <joint name="j_slide" type="prismatic">
    <parent link="a"/>
    <child link="b"/>
    <origin xyz="0.1 0.05 0.2" rpy="-0.4 0.25 1.1"/>
    <axis xyz="1 2 2"/>
    <limit lower="0" upper="0.3" effort="100" velocity="0.1"/>
  </joint>
  <joint name="j_spin" type="continuous">
    <parent link="b"/>
    <child link="c"/>
    <origin xyz="-0.05 0.12 0.08" rpy="0.7 0.1 -0.5"/>
    <axis xyz="0 -0.6 0.8"/>
  </joint>
  <joint name="j_mount" type="fixed">
    <parent link="c"/>
    <child link="d"/>
    <origin xyz="0.03 0.0 0.11" rpy="0 0.5 0"/>
  </joint>
  <joint name="j_wrist" type="revolute">
    <parent link="d"/>
    <child link="e"/>
    <origin xyz="0.0 0.04 0.09" rpy="1.2 -0.3 0.2"/>
    <axis xyz="0.8 0 -0.6"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="2"/>
  </joint>
  <joint name="j_tip" type="fixed">
    <parent link="e"/>
    <child link="tip"/>
    <origin xyz="0.01 -0.02 0.16" rpy="-0.2 0.3 0.1"/>
  </joint>
</robot>

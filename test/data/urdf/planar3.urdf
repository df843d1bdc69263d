<?xml version="1.0"?>
<!-- The course notes' 3-link planar chain: every joint axis is z, the links are L1 = 0.5 m, L2 = 0.4 m and
     L3 = 0.25 m along the x axis of their own link. The tool point is the origin of `tool`, L3 beyond joint3. -->
<robot name="planar3">
  <link name="base"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="tool"/>
  <!-- an unrelated branch, not on base -> tool -->
  <link name="camera"/>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/>
  </joint>
  <joint name="joint3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" velocity="2.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="camera_joint" type="floating">
    <parent link="base"/>
    <child link="camera"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!-- surgnav_arm6: a 6-joint serial arm with UR5-like dimensions (m, rad) holding a tracked probe.
     base_link -> shoulder_link -> upper_arm_link -> forearm_link -> wrist_1_link -> wrist_2_link -> wrist_3_link
     (six revolute joints), tool0 (the flange, z along the last joint axis), probe_link (a mount tilted off the
     flange axes) and probe_tip (the probe's tip, 0.16 m along the probe's z axis).
     Used by the kinematic-chain tests and benchmark, and by the simulated robot scene. -->
<robot name="surgnav_arm6">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>

  <link name="base_link">
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.075" length="0.08"/></geometry><material name="grey"/></visual>
  </link>
  <link name="shoulder_link">
    <visual><origin xyz="0 0.065 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.06" length="0.13"/></geometry><material name="blue"/></visual>
  </link>
  <link name="upper_arm_link">
    <visual><origin xyz="0 0 0.2125"/><geometry><cylinder radius="0.055" length="0.425"/></geometry><material name="grey"/></visual>
  </link>
  <link name="forearm_link">
    <visual><origin xyz="0 0 0.196"/><geometry><cylinder radius="0.045" length="0.392"/></geometry><material name="grey"/></visual>
  </link>
  <link name="wrist_1_link">
    <visual><origin xyz="0 0.05 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry><material name="blue"/></visual>
  </link>
  <link name="wrist_2_link">
    <visual><origin xyz="0 0 0.047"/><geometry><cylinder radius="0.04" length="0.095"/></geometry><material name="blue"/></visual>
  </link>
  <link name="wrist_3_link">
    <visual><origin xyz="0 0.04 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.035" length="0.08"/></geometry><material name="grey"/></visual>
  </link>
  <link name="tool0"/>
  <link name="probe_link">
    <visual><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.006" length="0.16"/></geometry><material name="grey"/></visual>
  </link>
  <link name="probe_tip"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.0892" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.15"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.1359 0" rpy="0 1.5708 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.15"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="150" velocity="3.15"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.3922" rpy="0 1.5708 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0947" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.5708 0 0"/>
  </joint>
  <!-- The probe holder: offset from the flange axis and tilted (about 24 deg), as a hand-made mount would be. -->
  <joint name="probe_mount_joint" type="fixed">
    <parent link="tool0"/>
    <child link="probe_link"/>
    <origin xyz="0.015 -0.01 0.045" rpy="0.35 -0.2 0.6"/>
  </joint>
  <joint name="probe_tip_joint" type="fixed">
    <parent link="probe_link"/>
    <child link="probe_tip"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/>
  </joint>
</robot>

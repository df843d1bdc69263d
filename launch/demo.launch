<!-- The demo scene: the navigation node beside the simulated tracker (used by `make demo`).
     roslaunch surgnav demo.launch [calibration_file:=...] [rate:=60] [seed:=1] [rviz:=false] [igtl:=false] [scene:=...]
                                   [sim_params:=...]
     igtl:=true also serves 3D Slicer on port 18944 (make demo igtl=true; doc/slicer.md).
     scene:=$(find surgnav)/config/robot_us_scene.yaml is the robot demo (make demo SCENARIO=robot; doc/robot.md).
     scene:=$(find surgnav)/config/consistency_scene.yaml sim_params:=$(find surgnav)/config/bump_demo_sim.yaml is the
     bumped-reference demo (make demo SCENARIO=bump; doc/consistency.md).
     sim:=false starts the node alone: make demo SCENARIO=motion and SCENARIO=us (doc/time.md, doc/ultrasound.md) are
     their own simulated devices (scripts/sim_devices.py). -->
<launch>
  <arg name="calibration_file" default="/tmp/surgnav_demo_calibration.yaml"/>
  <arg name="rate" default="60"/>
  <arg name="seed" default="1"/>
  <arg name="rviz" default="false"/>
  <arg name="igtl" default="false"/>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml" doc="the node's and the simulator's scene"/>
  <arg name="sim_params" default="" doc="YAML file of further simulator parameters (launch/sim.launch params)"/>
  <arg name="sim" default="true" doc="false: no surgnav_sim_tracker (the motion and ultrasound demos simulate their own devices)"/>
  <include file="$(find surgnav)/launch/navigation.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="igtl" value="$(arg igtl)"/>
    <arg name="output" value="log"/>
  </include>
  <include if="$(arg sim)" file="$(find surgnav)/launch/sim.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="rate" value="$(arg rate)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="params" value="$(arg sim_params)"/>
  </include>
</launch>

<!-- The demo scene: the navigation node beside the simulated tracker (used by `make demo`).
     roslaunch surgnav demo.launch [calibration_file:=...] [rate:=60] [seed:=1] [rviz:=false] [igtl:=false] [scene:=...]
     igtl:=true also serves 3D Slicer on port 18944 (make demo igtl=true; doc/slicer.md).
     scene:=$(find surgnav)/config/robot_us_scene.yaml is the robot demo (make demo SCENARIO=robot; doc/robot.md). -->
<launch>
  <arg name="calibration_file" default="/tmp/surgnav_demo_calibration.yaml"/>
  <arg name="rate" default="60"/>
  <arg name="seed" default="1"/>
  <arg name="rviz" default="false"/>
  <arg name="igtl" default="false"/>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml" doc="the node's and the simulator's scene"/>
  <include file="$(find surgnav)/launch/navigation.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="igtl" value="$(arg igtl)"/>
    <arg name="output" value="log"/>
  </include>
  <include file="$(find surgnav)/launch/sim.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="rate" value="$(arg rate)"/>
    <arg name="seed" value="$(arg seed)"/>
  </include>
</launch>

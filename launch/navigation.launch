<!-- The surgnav navigation node.
     roslaunch surgnav navigation.launch [scene:=...] [calibration_file:=...] [node_name:=surgnav] [rviz:=false] -->
<launch>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml" doc="scene YAML (frames, tracked bodies, static edges, watches)"/>
  <arg name="calibration_file" default="" doc="calibration file; empty = the scene's, 'none' = no persistence"/>
  <arg name="node_name" default="surgnav"/>
  <arg name="rviz" default="false"/>
  <arg name="output" default="screen"/>

  <node pkg="surgnav" type="surgnav_node" name="$(arg node_name)" output="$(arg output)" required="true">
    <param name="scene" value="$(arg scene)"/>
    <param name="calibration_file" value="$(arg calibration_file)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find surgnav)/config/surgnav.rviz"/>
</launch>

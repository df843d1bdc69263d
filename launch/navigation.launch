<!-- The surgnav navigation node.
     roslaunch surgnav navigation.launch [scene:=...] [calibration_file:=...] [node_name:=surgnav] [rviz:=false]
                                         [igtl:=false] [igtl_port:=18944]
     igtl:=true also starts surgnav_igtl_bridge, the OpenIGTLink server for 3D Slicer (doc/slicer.md). -->
<launch>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml" doc="scene YAML (frames, tracked bodies, static edges, watches)"/>
  <arg name="calibration_file" default="" doc="calibration file; empty = the scene's, 'none' = no persistence"/>
  <arg name="node_name" default="surgnav"/>
  <arg name="rviz" default="false"/>
  <arg name="output" default="screen"/>
  <arg name="igtl" default="false" doc="start the OpenIGTLink bridge for 3D Slicer"/>
  <arg name="igtl_port" default="18944" doc="TCP port of the OpenIGTLink server (Slicer connects as client)"/>

  <node pkg="surgnav" type="surgnav_node" name="$(arg node_name)" output="$(arg output)" required="true">
    <param name="scene" value="$(arg scene)"/>
    <param name="calibration_file" value="$(arg calibration_file)"/>
  </node>

  <!-- Not required: navigation goes on if the bridge cannot start (port in use, a bad igtl_name). -->
  <node if="$(arg igtl)" pkg="surgnav" type="surgnav_igtl_bridge" name="$(arg node_name)_igtl_bridge"
        output="$(arg output)">
    <param name="scene" value="$(arg scene)"/>
    <param name="navigation_node" value="$(arg node_name)"/>
    <param name="igtl_port" value="$(arg igtl_port)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find surgnav)/config/surgnav.rviz"/>
</launch>

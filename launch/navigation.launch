<!-- The surgnav navigation node.
     roslaunch surgnav navigation.launch [scene:=...] [calibration_file:=...] [node_name:=surgnav] [rviz:=false]
                                         [igtl:=false] [igtl_port:=18944] [igtl_bind:=127.0.0.1] [igtl_allow:=]
                                         [igtl_max_clients:=8]
     igtl:=true also starts surgnav_igtl_bridge, the OpenIGTLink server for 3D Slicer (doc/slicer.md). By default
     it serves this computer only; igtl_bind:=0.0.0.0 serves the network (then set igtl_allow). -->
<launch>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml" doc="scene YAML (frames, tracked bodies, static edges, watches)"/>
  <arg name="calibration_file" default="" doc="calibration file; empty = the scene's, 'none' = no persistence"/>
  <arg name="node_name" default="surgnav"/>
  <arg name="rviz" default="false"/>
  <arg name="output" default="screen"/>
  <arg name="igtl" default="false" doc="start the OpenIGTLink bridge for 3D Slicer"/>
  <arg name="igtl_port" default="18944" doc="TCP port of the OpenIGTLink server (Slicer connects as client)"/>
  <arg name="igtl_bind" default="127.0.0.1" doc="address the OpenIGTLink server listens on: 127.0.0.1 = this computer only, 0.0.0.0 = every interface"/>
  <arg name="igtl_allow" default="" doc="comma-separated numeric addresses of the clients admitted; empty = any that can reach igtl_bind"/>
  <arg name="igtl_max_clients" default="8" doc="OpenIGTLink clients at once; more are refused (closed at once, logged)"/>

  <node pkg="surgnav" type="surgnav_node" name="$(arg node_name)" output="$(arg output)" required="true">
    <param name="scene" value="$(arg scene)"/>
    <param name="calibration_file" value="$(arg calibration_file)"/>
  </node>

  <!-- Not required: navigation goes on if the bridge cannot start (port in use, a bad igtl_name). Respawned:
       whatever ends it, Slicer gets its server back (and the latched edges) a few seconds later. -->
  <node if="$(arg igtl)" pkg="surgnav" type="surgnav_igtl_bridge" name="$(arg node_name)_igtl_bridge"
        output="$(arg output)" respawn="true" respawn_delay="2">
    <param name="scene" value="$(arg scene)"/>
    <param name="navigation_node" value="$(arg node_name)"/>
    <param name="igtl_port" value="$(arg igtl_port)"/>
    <param name="igtl_bind" value="$(arg igtl_bind)"/>
    <param name="igtl_allow" type="str" value="$(arg igtl_allow)"/>
    <param name="igtl_max_clients" value="$(arg igtl_max_clients)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find surgnav)/config/surgnav.rviz"/>
</launch>

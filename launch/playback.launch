<!-- Plays a bag of tracker poses under use_sim_time into the navigation node: the node uses the messages'
     stamps and the bag's /clock, so it answers as it did live.
     roslaunch surgnav playback.launch bag:=/path/to.bag [scene:=...] [rate:=1] [loop:=false] [start_delay:=1] -->
<launch>
  <arg name="bag"/>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml"/>
  <arg name="calibration_file" default="none"/>
  <arg name="node_name" default="surgnav"/>
  <arg name="rate" default="1"/>
  <arg name="loop" default="false"/>
  <arg name="start_delay" default="1.0" doc="s of wall time before playing, so the node is subscribed"/>
  <arg name="required" default="false" doc="true: end the launch when the bag has played"/>

  <arg name="loop_flag" value="$(eval '--loop' if arg('loop') else '')"/>

  <param name="use_sim_time" value="true"/>
  <include file="$(find surgnav)/launch/navigation.launch">
    <arg name="scene" value="$(arg scene)"/>
    <arg name="calibration_file" value="$(arg calibration_file)"/>
    <arg name="node_name" value="$(arg node_name)"/>
  </include>
  <node pkg="rosbag" type="play" name="playback" required="$(arg required)" output="screen"
        args="--clock --rate=$(arg rate) --delay=$(arg start_delay) $(arg loop_flag) $(arg bag)"/>
</launch>

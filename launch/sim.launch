<!-- Simulated optical tracker (src/surgnav_sim_tracker.cpp): publishes the scene's tracked bodies with
     marker-FLE noise and occlusions, the ground truth on ~ground_truth/*, and the scenario phase on ~phase.
     roslaunch surgnav sim.launch [rate:=60] [seed:=1] [scene:=...] [duration:=0] [start_delay:=0] [params:=...]
     params:= a YAML file of further private parameters (the bump, landmark rests, trace_duration; e.g.
     $(find surgnav)/config/bump_demo_sim.yaml, the simulator of make demo SCENARIO=bump). -->
<launch>
  <arg name="rate" default="60" doc="Hz, up to 1000"/>
  <arg name="seed" default="1" doc="occlusion schedule and noise"/>
  <arg name="scene" default="$(find surgnav)/config/default_scene.yaml"/>
  <arg name="duration" default="0" doc="s of scenario time; 0 = run forever (the 100 s scenario loops)"/>
  <arg name="start_delay" default="0" doc="s of wall time before the first sample"/>
  <arg name="noise" default="true"/>
  <arg name="occlusions" default="true"/>
  <arg name="node_name" default="surgnav_sim_tracker"/>
  <arg name="required" default="false" doc="true: end the launch when the simulator ends (finite duration)"/>
  <arg name="params" default="" doc="YAML file of further private parameters (src/surgnav_sim_tracker.cpp)"/>

  <node pkg="surgnav" type="surgnav_sim_tracker" name="$(arg node_name)" output="screen" required="$(arg required)">
    <param name="rate" value="$(arg rate)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="scene" value="$(arg scene)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="start_delay" value="$(arg start_delay)"/>
    <param name="noise" value="$(arg noise)"/>
    <param name="occlusions" value="$(arg occlusions)"/>
    <rosparam command="load" file="$(arg params)" if="$(eval arg('params') != '')"/>
  </node>
</launch>

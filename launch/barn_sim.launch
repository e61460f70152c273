<launch>
  <!-- One BARN trial in the package's simulator: barn_sim + lics.launch + barn_trial (the harness's run.py).
       World: index world_idx of worlds_dir, or (worlds_dir empty) a generated world from seed. The indices
       300-359 are DynaBARN worlds (moving obstacles; worlds_dir a DynaBARN folder: keyframes.json and
       world_files/world_K.world for index 300 + K): the DynaBARN spawn and goal, and the moving obstacles as a
       MarkerArray on /lics/obstacles. -->
  <arg name="world_idx" default="0"/>
  <arg name="worlds_dir" default="" doc="BARN folder (world_files/, path_files/) or DynaBARN folder (keyframes.json, world_files/); empty: generated world"/>
  <arg name="seed" default="0" doc="generator seed when worlds_dir is empty"/>
  <arg name="scene" default="" doc="test scene instead of a world: empty | wall"/>
  <arg name="real_time_factor" default="4.0" doc="simulated seconds per wall second (> 1 allowed)"/>
  <arg name="scan_rate" default="20.0" doc="Hz (the BARN Jackal's laser runs at 50)"/>
  <arg name="dynamics" default="gazebo" doc="the robot's dynamics profile: gazebo | ideal | stress (lics.sim.dynamics)"/>
  <arg name="dynamics_opt" default="" doc="overrides of its values, e.g. 'latency=0.1,tau_v=0.25'"/>
  <arg name="policy" default="lics"/>
  <arg name="model" default="$(find lics)/models/lics.pt"/>
  <arg name="max_v" default="1.4"/>
  <arg name="lookahead" default="2.0"/>
  <arg name="use_safety" default="true"/>
  <arg name="planner" default="astar"/>
  <arg name="nodelet_manager" default=""/>
  <arg name="timeout" default="100.0" doc="trial timeout, s of simulated time"/>
  <arg name="out" default="" doc="out.txt to append the result line to"/>
  <arg name="png" default="" doc="trajectory PNG to write"/>
  <arg name="trial" default="true" doc="run barn_trial"/>
  <arg name="trial_required" default="true" doc="shut everything down when the trial ends"/>
  <arg name="use_action" default="true" doc="barn_trial sends the goal via the move_base action"/>
  <arg name="send_goal" default="false" doc="lics_node sends the goal itself (for runs without barn_trial)"/>
  <arg name="cmd_topic" default="" doc="override of lics_node's output topic (recording: /lics/expert_cmd)"/>
  <arg name="dynabarn_phase" default="-1.0" doc="DynaBARN: the obstacles' animation time at the start, s (negative: drawn from seed)"/>
  <arg name="stack" default="true" doc="start lics.launch (false: the simulator and the trial only)"/>
  <arg name="dynabarn" value="$(eval 300 &lt;= int(arg('world_idx')) &lt; 360)"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="lics" type="barn_sim" name="barn_sim" output="screen" required="true">
    <rosparam command="load" file="$(find lics)/config/barn_sim.yaml"/>
    <param name="worlds_dir" value="$(arg worlds_dir)"/>
    <param name="world_idx" value="$(arg world_idx)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="scene" value="$(arg scene)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="scan_rate" value="$(arg scan_rate)"/>
    <param name="dynamics" value="$(arg dynamics)"/>
    <param name="dynamics_opt" type="str" value="$(arg dynamics_opt)"/>
    <param name="dynabarn_phase" value="$(arg dynabarn_phase)"/>
  </node>

  <include if="$(arg stack)" file="$(find lics)/launch/lics.launch">
    <arg name="policy" value="$(arg policy)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="max_v" value="$(arg max_v)"/>
    <arg name="lookahead" value="$(arg lookahead)"/>
    <arg name="use_safety" value="$(arg use_safety)"/>
    <arg name="planner" value="$(arg planner)"/>
    <arg name="nodelet_manager" value="$(arg nodelet_manager)"/>
    <arg name="send_goal" value="$(arg send_goal)"/>
    <!-- The goal in odom: BARN (0, 10); DynaBARN (-20, 0), the world point (-9, 0) from the spawn (11, 0). -->
    <arg name="goal_x" value="$(eval -20.0 if arg('dynabarn') else 0.0)"/>
    <arg name="goal_y" value="$(eval 0.0 if arg('dynabarn') else 10.0)"/>
    <arg name="cmd_topic" value="$(arg cmd_topic)"/>
    <!-- Simulated time runs real_time_factor times faster: keep the watchdog's budget at 0.15 s of wall time. -->
    <arg name="watchdog_timeout" value="$(eval 0.15 * max(1.0, float(arg('real_time_factor'))))"/>
    <arg name="safety_timeout" value="$(eval 0.1 * max(1.0, float(arg('real_time_factor'))))"/>
    <arg name="stamp_tolerance" value="$(eval 0.2 * max(1.0, float(arg('real_time_factor'))))"/>
  </include>

  <node if="$(arg trial)" pkg="lics" type="barn_trial" name="barn_trial" output="screen"
        required="$(arg trial_required)">
    <param name="worlds_dir" value="$(arg worlds_dir)"/>
    <param name="world_idx" value="$(arg world_idx)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="scene" value="$(arg scene)"/>
    <param name="timeout" value="$(arg timeout)"/>
    <param name="out_file" value="$(arg out)"/>
    <param name="png" value="$(arg png)"/>
    <param name="use_action" value="$(arg use_action)"/>
  </node>
</launch>

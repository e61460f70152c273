<launch>
  <!-- LiCS, the submission: global planner (unless a real move_base runs) + lics_node + safety-check nodelet.
       Topics as in the BARN stack: /front/scan, /odometry/filtered, the plan topic in; /cmd_vel out. -->
  <arg name="policy" default="lics" doc="lics | fsmt | dwa | goal"/>
  <arg name="model" default="$(find lics)/models/lics.pt" doc="LiCS checkpoint (policy lics)"/>
  <arg name="max_v" default="1.4" doc="m/s"/>
  <arg name="max_w" default="3.14" doc="rad/s"/>
  <arg name="lookahead" default="2.0" doc="local-goal distance L, m"/>
  <arg name="beams" default="720" doc="scans are resampled to this many beams"/>
  <arg name="use_safety" default="true" doc="route commands through the safety nodelet"/>
  <arg name="plan_topic" default="/move_base/GlobalPlanner/plan"/>
  <arg name="use_move_base" default="false" doc="a real move_base provides the plan and the action"/>
  <arg name="planner" default="astar" doc="astar | reference | straight (our planner node, when use_move_base is false)"/>
  <arg name="send_goal" default="false" doc="lics_node sends the goal (goal_x, goal_y) in odom itself"/>
  <arg name="goal_x" default="0.0" doc="m in odom: BARN (0, 10), DynaBARN (-20, 0)"/>
  <arg name="goal_y" default="10.0" doc="m in odom"/>
  <arg name="cmd_topic" default="" doc="override of lics_node's output topic (recording: /lics/expert_cmd)"/>
  <arg name="lics_params" default="$(find lics)/config/lics_node.yaml"/>
  <arg name="safety_params" default="$(find lics)/config/safety.yaml"/>
  <arg name="nodelet_manager" default="" doc="load the safety nodelet into this manager (empty: standalone)"/>
  <arg name="launch_prefix" default="" doc="prefix of lics_node and the safety node, e.g. 'nice -n -10'"/>
  <arg name="watchdog_timeout" default="0.15" doc="safety watchdog: no command for this long (ROS time) -> stop, s"/>
  <arg name="stamp_tolerance" default="0.2" doc="scans / odometry stamped further ahead of the clock are dropped, s"/>
  <arg name="safety_timeout" default="0.1" doc="lics_node: no safety heartbeat for this long (ROS time) -> it is gone, s"/>
  <!-- Dead nodes: lics_node respawns (after 1 s); the safety check respawns too rather than being required: while
       it is gone lics_node logs it, stops its raw commands and sends zero straight to /cmd_vel, so the base is held
       still and the stack comes back with the check; required would end lics_node as well, leaving the base with
       nobody to command zero (only its own command timeout would stop it). -->

  <node unless="$(arg use_move_base)" pkg="lics" type="global_planner" name="global_planner" output="screen">
    <rosparam command="load" file="$(find lics)/config/global_planner.yaml"/>
    <param name="planner" value="$(arg planner)"/>
    <param name="plan_topic" value="$(arg plan_topic)"/>
  </node>

  <node pkg="lics" type="lics_node" name="lics_node" output="screen" launch-prefix="$(arg launch_prefix)"
        respawn="true" respawn_delay="1.0">
    <rosparam command="load" file="$(arg lics_params)"/>
    <param name="policy" value="$(arg policy)"/>
    <param name="model" value="$(arg model)"/>
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="lookahead" value="$(arg lookahead)"/>
    <param name="beams" value="$(arg beams)"/>
    <param name="use_safety" value="$(arg use_safety)"/>
    <param name="plan_topic" value="$(arg plan_topic)"/>
    <param name="send_goal" value="$(arg send_goal)"/>
    <param name="goal_x" value="$(arg goal_x)"/>
    <param name="goal_y" value="$(arg goal_y)"/>
    <param name="cmd_topic" value="$(arg cmd_topic)"/>
    <param name="safety_timeout" value="$(arg safety_timeout)"/>
    <param name="stamp_tolerance" value="$(arg stamp_tolerance)"/>
  </node>

  <group if="$(arg use_safety)">
    <node if="$(eval arg('nodelet_manager') == '')" pkg="lics" type="safety_check_node" name="safety_check"
          output="screen" launch-prefix="$(arg launch_prefix)" respawn="true" respawn_delay="1.0">
      <rosparam command="load" file="$(arg safety_params)"/>
      <param name="cmd_timeout" value="$(arg watchdog_timeout)"/>
      <param name="scan_timeout" value="$(eval float(arg('watchdog_timeout')) + 0.05)"/>
      <param name="stamp_tolerance" value="$(arg stamp_tolerance)"/>
    </node>
    <node unless="$(eval arg('nodelet_manager') == '')" pkg="nodelet" type="nodelet" name="safety_check"
          args="load lics/SafetyCheckNodelet $(arg nodelet_manager)" output="screen"
          respawn="true" respawn_delay="1.0">
      <rosparam command="load" file="$(arg safety_params)"/>
      <param name="cmd_timeout" value="$(arg watchdog_timeout)"/>
      <param name="scan_timeout" value="$(eval float(arg('watchdog_timeout')) + 0.05)"/>
      <param name="stamp_tolerance" value="$(arg stamp_tolerance)"/>
    </node>
  </group>
</launch>

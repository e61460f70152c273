<launch>
  <!-- One demonstration of an expert in the package's simulator, recorded as in the paper: the expert's command
       (/lics/expert_cmd, the label) goes through the noise injector (+ N(0, sigma^2) on v and w) to /cmd_vel, and
       rosbag records the DESIGN §5 topics; barn_trial ends the run and writes /lics/metadata (world, expert,
       sigma, limits, outcome). Read the bag with `lics dataset` / `lics train` (lics.data.reader). -->
  <arg name="world_idx" default="0"/>
  <arg name="worlds_dir" default=""/>
  <arg name="seed" default="0"/>
  <arg name="expert" default="fsmt" doc="the demonstrating policy: fsmt | dwa | goal"/>
  <arg name="sigma" default="0.25" doc="σ of the execution noise, m/s and rad/s"/>
  <arg name="noise_seed" default="0"/>
  <arg name="max_v" default="2.0"/>
  <arg name="max_w" default="3.14"/>
  <arg name="lookahead" default="2.0"/>
  <arg name="planner" default="astar"/>
  <arg name="plan_topic" default="/move_base/GlobalPlanner/plan"/>
  <arg name="real_time_factor" default="2.0"/>
  <arg name="timeout" default="100.0"/>
  <arg name="bag" default="$(optenv ROS_HOME /tmp)/lics_demo.bag" doc="output bag (uncompressed)"/>
  <arg name="out" default=""/>
  <arg name="trial_required" default="true"/>
  <arg name="dynamics" default="gazebo" doc="the robot's dynamics profile: gazebo | ideal | stress"/>
  <arg name="dynamics_opt" default="" doc="overrides of its values, e.g. 'latency=0.1'"/>

  <include file="$(find lics)/launch/barn_sim.launch">
    <arg name="world_idx" value="$(arg world_idx)"/>
    <arg name="worlds_dir" value="$(arg worlds_dir)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="policy" value="$(arg expert)"/>
    <arg name="max_v" value="$(arg max_v)"/>
    <arg name="lookahead" value="$(arg lookahead)"/>
    <arg name="planner" value="$(arg planner)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="timeout" value="$(arg timeout)"/>
    <arg name="out" value="$(arg out)"/>
    <arg name="use_safety" value="false"/>
    <arg name="cmd_topic" value="/lics/expert_cmd"/>
    <arg name="trial_required" value="$(arg trial_required)"/>
    <arg name="dynamics" value="$(arg dynamics)"/>
    <arg name="dynamics_opt" value="$(arg dynamics_opt)"/>
  </include>

  <node pkg="lics" type="noise_injector" name="noise_injector" output="screen">
    <param name="sigma" value="$(arg sigma)"/>
    <param name="seed" value="$(arg noise_seed)"/>
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="input_topic" value="/lics/expert_cmd"/>
    <param name="output_topic" value="/cmd_vel"/>
  </node>

  <group ns="barn_trial">
    <param name="metadata" value="true"/>
    <param name="expert" value="$(arg expert)"/>
    <param name="noise_sigma" value="$(arg sigma)"/>
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="lookahead" value="$(arg lookahead)"/>
    <param name="planner" value="$(arg planner)"/>
    <param name="label_topic" value="/lics/expert_cmd"/>
  </group>

  <node pkg="rosbag" type="record" name="record" output="screen"
        args="-O $(arg bag) /front/scan /odometry/filtered $(arg plan_topic) /lics/expert_cmd /cmd_vel /lics/metadata"/>
</launch>

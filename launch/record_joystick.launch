<launch>
  <!-- Joystick demonstrations: a PS4 pad (joy_node of the ROS `joy` package, not in Debian: install it on the
       robot or set start_joy:=false and publish /joy yourself) -> joy_teleop -> the noise injector (sigma 0 by
       default: the human's command is executed as it is) -> /cmd_vel, recorded with rosbag. The label of a
       joystick bag is the executed /cmd_vel, counted only while the deadman (L1) is held (lics.data.reader).
       On the real robot a real move_base provides the plan (set the goal in RViz); sim:=true runs the package's
       simulator and global planner instead. -->
  <arg name="sim" default="false" doc="drive in the package's simulator instead of the real robot"/>
  <arg name="start_joy" default="true"/>
  <arg name="joy_dev" default="/dev/input/js0"/>
  <arg name="sigma" default="0.0"/>
  <arg name="max_v" default="2.0"/>
  <arg name="max_w" default="3.14"/>
  <arg name="plan_topic" default="/move_base/GlobalPlanner/plan"/>
  <arg name="bag" default="$(optenv ROS_HOME /tmp)/lics_joystick.bag"/>
  <arg name="world_idx" default="0"/>
  <arg name="worlds_dir" default=""/>
  <arg name="seed" default="0"/>
  <arg name="real_time_factor" default="1.0"/>

  <group if="$(arg sim)">
    <param name="/use_sim_time" value="true"/>
    <node pkg="lics" type="barn_sim" name="barn_sim" output="screen" required="true">
      <rosparam command="load" file="$(find lics)/config/barn_sim.yaml"/>
      <param name="worlds_dir" value="$(arg worlds_dir)"/>
      <param name="world_idx" value="$(arg world_idx)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="real_time_factor" value="$(arg real_time_factor)"/>
    </node>
    <node pkg="lics" type="global_planner" name="global_planner" output="screen">
      <rosparam command="load" file="$(find lics)/config/global_planner.yaml"/>
      <param name="plan_topic" value="$(arg plan_topic)"/>
    </node>
    <node pkg="lics" type="barn_trial" name="barn_trial" output="screen" required="true">
      <param name="worlds_dir" value="$(arg worlds_dir)"/>
      <param name="world_idx" value="$(arg world_idx)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="metadata" value="true"/>
      <param name="expert" value="joystick"/>
      <param name="noise_sigma" value="$(arg sigma)"/>
      <param name="max_v" value="$(arg max_v)"/>
      <param name="max_w" value="$(arg max_w)"/>
      <param name="label_topic" value="/cmd_vel"/>
    </node>
  </group>

  <node if="$(arg start_joy)" pkg="joy" type="joy_node" name="joy_node">
    <param name="dev" value="$(arg joy_dev)"/>
    <param name="autorepeat_rate" value="20.0"/>
  </node>
  <node pkg="lics" type="joy_teleop" name="joy_teleop" output="screen">
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="output_topic" value="/lics/teleop_cmd"/>
  </node>
  <node pkg="lics" type="noise_injector" name="noise_injector" output="screen">
    <param name="sigma" value="$(arg sigma)"/>
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="input_topic" value="/lics/teleop_cmd"/>
    <param name="output_topic" value="/cmd_vel"/>
  </node>
  <node pkg="rosbag" type="record" name="record" output="screen"
        args="-O $(arg bag) /front/scan /odometry/filtered $(arg plan_topic) /cmd_vel /joy /lics/metadata"/>
</launch>

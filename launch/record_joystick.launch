<launch>
  <!-- Human demonstrations: a driver publishes /joy (PS4 layout) -> joy_teleop -> the noise injector (sigma 0 by
       default: the human's command is executed as it is) -> /cmd_vel, recorded with rosbag. The label of such a
       bag is the executed /cmd_vel, counted only while the deadman (L1) is held (lics.data.reader).
       driver:=auto      the package's gamepad driver (joy_driver: /dev/input/jsN, no dependency), or the ROS joy
                         package's joy_node when that is installed (Debian does not ship it)
       driver:=lics      always the package's gamepad driver
       driver:=joy_node  the ROS joy package's joy_node
       driver:=keyboard  keyboard_teleop in this terminal (or in tty:=/dev/pts/N): w/a/s/d or arrows, held
       start_joy:=false  no driver: publish /joy yourself
       On the real robot a real move_base provides the plan (set the goal in RViz); sim:=true runs the package's
       simulator, its global planner and barn_trial, which ends the recording when the trial ends. -->
  <arg name="sim" default="false" doc="drive in the package's simulator instead of the real robot"/>
  <arg name="driver" default="auto" doc="auto | lics | joy_node | keyboard"/>
  <arg name="start_joy" default="true" doc="start the driver (false: publish /joy yourself)"/>
  <arg name="joy_dev" default="/dev/input/js0" doc="gamepad: /dev/input/jsN, a FIFO or file of js events, or /dev/input/eventN (evdev)"/>
  <arg name="deadzone" default="0.05"/>
  <arg name="autorepeat_rate" default="20.0" doc="Hz"/>
  <arg name="tty" default="" doc="keyboard: the terminal to read (empty: this one)"/>
  <arg name="sigma" default="0.0"/>
  <arg name="max_v" default="2.0"/>
  <arg name="max_w" default="3.14"/>
  <arg name="plan_topic" default="/move_base/GlobalPlanner/plan"/>
  <arg name="planner" default="astar" doc="sim: astar | static"/>
  <arg name="bag" default="$(optenv ROS_HOME /tmp)/lics_joystick.bag"/>
  <arg name="world_idx" default="0"/>
  <arg name="worlds_dir" default=""/>
  <arg name="seed" default="0"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="timeout" default="100.0" doc="sim: trial time limit, s of simulated time"/>
  <arg name="trial_required" default="true" doc="sim: the recording ends with the trial"/>
  <arg name="out" default="" doc="sim: out.txt to append the trial's result line to"/>
  <arg name="dynamics" default="gazebo" doc="sim: the robot's dynamics profile: gazebo | ideal | stress"/>
  <arg name="dynamics_opt" default="" doc="sim: overrides of its values, e.g. 'latency=0.1'"/>
  <arg name="view" default="true" doc="keyboard: draw the driver's view (scan, local goal) in the terminal"/>
  <!-- With the keyboard the terminal shows the driver's view: the other nodes log to files (~/.ros/log). -->
  <arg name="node_output" value="$(eval 'log' if arg('driver') == 'keyboard' and arg('view') else 'screen')"/>

  <group if="$(arg sim)">
    <param name="/use_sim_time" value="true"/>
    <node pkg="lics" type="barn_sim" name="barn_sim" output="$(arg node_output)" required="true">
      <rosparam command="load" file="$(find lics)/config/barn_sim.yaml"/>
      <param name="worlds_dir" value="$(arg worlds_dir)"/>
      <param name="world_idx" value="$(arg world_idx)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="real_time_factor" value="$(arg real_time_factor)"/>
      <param name="dynamics" value="$(arg dynamics)"/>
      <param name="dynamics_opt" type="str" value="$(arg dynamics_opt)"/>
    </node>
    <node pkg="lics" type="global_planner" name="global_planner" output="$(arg node_output)">
      <rosparam command="load" file="$(find lics)/config/global_planner.yaml"/>
      <param name="planner" value="$(arg planner)"/>
      <param name="plan_topic" value="$(arg plan_topic)"/>
    </node>
    <node pkg="lics" type="barn_trial" name="barn_trial" output="$(arg node_output)" required="$(arg trial_required)">
      <param name="worlds_dir" value="$(arg worlds_dir)"/>
      <param name="world_idx" value="$(arg world_idx)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="timeout" value="$(arg timeout)"/>
      <param name="out_file" value="$(arg out)"/>
      <param name="metadata" value="true"/>
      <param name="expert" value="$(eval 'keyboard' if arg('driver') == 'keyboard' else 'joystick')"/>
      <param name="noise_sigma" value="$(arg sigma)"/>
      <param name="max_v" value="$(arg max_v)"/>
      <param name="max_w" value="$(arg max_w)"/>
      <param name="planner" value="$(arg planner)"/>
      <param name="label_topic" value="/cmd_vel"/>
    </node>
  </group>

  <group if="$(arg start_joy)">
    <node if="$(eval arg('driver') == 'joy_node')" pkg="joy" type="joy_node" name="joy_node">
      <param name="dev" value="$(arg joy_dev)"/>
      <param name="deadzone" value="$(arg deadzone)"/>
      <param name="autorepeat_rate" value="$(arg autorepeat_rate)"/>
    </node>
    <node if="$(eval arg('driver') in ('auto', 'lics'))" pkg="lics" type="joy_driver" name="joy_node"
          output="$(arg node_output)" args="$(eval '--prefer-joy-node' if arg('driver') == 'auto' else '')">
      <param name="dev" value="$(arg joy_dev)"/>
      <param name="deadzone" value="$(arg deadzone)"/>
      <param name="autorepeat_rate" value="$(arg autorepeat_rate)"/>
    </node>
    <node if="$(eval arg('driver') == 'keyboard')" pkg="lics" type="keyboard_teleop" name="keyboard_teleop"
          output="screen">
      <param name="tty" value="$(arg tty)"/>
      <param name="view" value="$(arg view)"/>
      <param name="plan_topic" value="$(arg plan_topic)"/>
    </node>
  </group>
  <node pkg="lics" type="joy_teleop" name="joy_teleop" output="$(arg node_output)">
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="output_topic" value="/lics/teleop_cmd"/>
  </node>
  <node pkg="lics" type="noise_injector" name="noise_injector" output="$(arg node_output)">
    <param name="sigma" value="$(arg sigma)"/>
    <param name="max_v" value="$(arg max_v)"/>
    <param name="max_w" value="$(arg max_w)"/>
    <param name="input_topic" value="/lics/teleop_cmd"/>
    <param name="output_topic" value="/cmd_vel"/>
  </node>
  <node pkg="rosbag" type="record" name="record" output="$(arg node_output)"
        args="-O $(arg bag) /front/scan /odometry/filtered $(arg plan_topic) /cmd_vel /joy /lics/metadata"/>
</launch>

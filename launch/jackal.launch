<launch>
  <!-- LiCS on a real Jackal: the robot's own move_base provides the global plan (and the move_base action),
       the front UST-20LX's 1081-beam scan is resampled to the model's 720 beams, the local goal is taken at
       L = 1 m, and the safety nodelet vets every command. Start the robot's driver and move_base first (or name
       their launch file in move_base_launch), then set a goal in RViz (config/lics.rviz). -->
  <arg name="model" default="$(find lics)/models/lics.pt"/>
  <arg name="policy" default="lics"/>
  <arg name="max_v" default="1.0" doc="m/s"/>
  <arg name="max_w" default="3.14" doc="rad/s"/>
  <arg name="plan_topic" default="/move_base/GlobalPlanner/plan" doc="NavfnROS: /move_base/NavfnROS/plan"/>
  <arg name="move_base_launch" default="" doc="optional launch file of the robot's move_base to include"/>
  <arg name="send_goal" default="false"/>
  <arg name="rviz" default="false"/>

  <include if="$(eval arg('move_base_launch') != '')" file="$(arg move_base_launch)"/>

  <include file="$(find lics)/launch/lics.launch">
    <arg name="policy" value="$(arg policy)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="max_v" value="$(arg max_v)"/>
    <arg name="max_w" value="$(arg max_w)"/>
    <arg name="lookahead" value="1.0"/>
    <arg name="beams" value="720"/>
    <arg name="use_safety" value="true"/>
    <arg name="use_move_base" value="true"/>
    <arg name="plan_topic" value="$(arg plan_topic)"/>
    <arg name="send_goal" value="$(arg send_goal)"/>
    <arg name="lics_params" value="$(find lics)/config/jackal.yaml"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find lics)/config/lics.rviz"/>
</launch>

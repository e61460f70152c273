<launch>
  <!-- The BARN Challenge submission: what section 1 of the harness's run.py starts (see docs/barn-submission.md).
       Gazebo and the Jackal come from the harness; this starts the package's A* planner node (it serves the
       move_base action the harness sends the goal to), lics_node and the safety check. -->
  <arg name="max_v" default="1.4" doc="m/s: the speed of the model card's A* rows"/>
  <arg name="model" default="$(find lics)/models/lics.pt" doc="the run time loads models/lics.onnx + lics.runtime.json (+ lics.runtime.npz)"/>
  <include file="$(find lics)/launch/lics.launch">
    <arg name="policy" value="lics"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="max_v" value="$(arg max_v)"/>
    <arg name="lookahead" value="2.0"/>
    <arg name="planner" value="astar"/>
    <arg name="use_move_base" value="false"/>
    <arg name="use_safety" value="true"/>
  </include>
</launch>

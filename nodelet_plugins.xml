<library path="lib/liblics_safety_check_nodelet">
  <class name="lics/SafetyCheckNodelet" type="lics::SafetyCheckNodelet" base_class_type="nodelet::Nodelet">
    <description>Vets every LiCS velocity command against the latest scan (linear / radial ROI, time to
      collision, watchdog) and publishes the safe command on /cmd_vel.</description>
  </class>
</library>

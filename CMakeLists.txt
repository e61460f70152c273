cmake_minimum_required(VERSION 3.0.2)
project(lics)
# tools/*.sh are development scripts the Makefile runs (make demo, make bench), not rosrun executables.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(catkin REQUIRED COMPONENTS
  geometry_msgs
  nav_msgs
  nodelet
  pluginlib
  roscpp
  sensor_msgs
  std_msgs
  tf2
  tf2_eigen
  tf2_geometry_msgs
  tf2_ros
)
find_package(Eigen3 REQUIRED)

catkin_python_setup()

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES ${PROJECT_NAME}_safety_check_nodelet
  CATKIN_DEPENDS geometry_msgs nav_msgs nodelet pluginlib roscpp sensor_msgs std_msgs tf2 tf2_eigen tf2_geometry_msgs tf2_ros
  DEPENDS EIGEN3
)

include_directories(include ${catkin_INCLUDE_DIRS} ${EIGEN3_INCLUDE_DIRS})

# The safety check: Eigen-only geometry in include/lics/safety_check.hpp, ROS wiring in the nodelet.
add_library(${PROJECT_NAME}_safety_check_nodelet src/safety_check_nodelet.cpp)
target_link_libraries(${PROJECT_NAME}_safety_check_nodelet ${catkin_LIBRARIES})
add_dependencies(${PROJECT_NAME}_safety_check_nodelet ${catkin_EXPORTED_TARGETS})

# Standalone node: a nodelet::Loader wrapper around the same plugin.
add_executable(safety_check_node src/safety_check_node.cpp)
target_link_libraries(safety_check_node ${catkin_LIBRARIES})
add_dependencies(safety_check_node ${catkin_EXPORTED_TARGETS})

# Python nodes: a few lines each; the logic lives in the Python package (ros/ adapters).
catkin_install_python(PROGRAMS
  nodes/barn_sim
  nodes/barn_trial
  nodes/global_planner
  nodes/joy_driver
  nodes/joy_teleop
  nodes/keyboard_teleop
  nodes/${PROJECT_NAME}_node
  nodes/noise_injector
  nodes/fault_relay
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

install(TARGETS ${PROJECT_NAME}_safety_check_nodelet safety_check_node
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)
install(DIRECTORY include/${PROJECT_NAME}/
  DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION}
)
install(FILES nodelet_plugins.xml
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)
install(DIRECTORY config launch models
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)

if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_safety_check test/test_safety_check.cpp)
  if(TARGET test_safety_check)
    target_link_libraries(test_safety_check ${catkin_LIBRARIES})
    target_compile_definitions(test_safety_check PRIVATE LICS_TEST_DIR="${CMAKE_CURRENT_SOURCE_DIR}/test")
  endif()

  find_package(rostest REQUIRED)
  add_rostest(test/rostest/safety_watchdog.test)
  add_rostest(test/rostest/closed_loop.test)
  add_rostest(test/rostest/safety_wall.test)
  add_rostest(test/rostest/watchdog_kill.test)
  add_rostest(test/rostest/planner_action.test)
  add_rostest(test/rostest/node_io.test)
  add_rostest(test/rostest/record_fsmt.test)
  add_rostest(test/rostest/record_gamepad.test)
  add_rostest(test/rostest/record_keyboard.test)
  add_rostest(test/rostest/faults.test)
  add_rostest(test/rostest/cmd_delay.test)
  add_rostest(test/rostest/planner_time_jump.test)
  add_rostest(test/rostest/dynabarn_markers.test)
endif()

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.1.0</version>
  <description>Stand-in for ROS 2's tf2_msgs with only tf2_msgs/msg/TFMessage (the message of /tf and /tf_static, defined as upstream, so its type hash is the official one), for environments with no tf2_msgs: the ROS 2 Kilted wheels on PyPI have none. Built by flapping_sil's setup.py; refuses to build where a full tf2_msgs is installed. See flapping_sil's docs/messages.md.</description>
  <maintainer email="flapping-sil@users.noreply.github.com">flapping_sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <build_depend>rosidl_default_generators</build_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

<?xml version="1.0"?>
<!--
  The models of mmvs_drake as a ROS package, so that Drake's parser (and ROS
  tools) find them by package://mmvs_drake_models/<file> URLs. Installed with
  the Python package as mmvs_drake/models/ (pyproject.toml).
-->
<package format="2">
  <name>mmvs_drake_models</name>
  <version>0.1.0</version>
  <description>
    SDF models of the mmvs_drake toolkit: the mobile manipulator (and its
    identified platform parameters chi), the target with two markers, the floor.
  </description>
  <maintainer email="maintainers@example.com">mmvs_drake maintainers</maintainer>
  <license>BSD-3-Clause</license>
</package>

<?xml version="1.0"?>
<!-- TEST-ONLY ROS package (tests/test_vendor_model.py): a vendor's description package. -->
<package format="2">
  <name>tiny_description</name>
  <version>0.0.1</version>
  <description>A tiny mobile manipulator as a vendor might publish it.</description>
  <maintainer email="maintainers@example.com">mmvs_drake maintainers</maintainer>
  <license>BSD-3-Clause</license>
</package>

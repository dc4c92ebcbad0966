<?xml version="1.0"?>
<!-- TEST-ONLY model (tests/test_vendor_model.py), written as a vendor publishes one: mesh
     URLs of its own package, an STL collision mesh (Drake's hull takes OBJ/VTK/glTF only),
     a visual mesh that is not shipped, a continuous wheel to lock, a prismatic lift, a
     continuous pan and a revolute tilt, no <transmission> and no camera frame. -->
<robot name="tiny">
  <link name="base">
    <inertial><origin xyz="0 0 0.1"/><mass value="10"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://tiny_description/meshes/base.dae"/></geometry></visual>
    <collision><origin xyz="0 0 0.1"/>
      <geometry><mesh filename="package://tiny_description/meshes/cube.stl" scale="0.6 0.3 0.2"/></geometry></collision>
  </link>
  <link name="wheel">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wheel_joint" type="continuous">
    <parent link="base"/><child link="wheel"/><origin xyz="0 0.2 0.05"/><axis xyz="0 1 0"/>
    <dynamics damping="1.0" friction="0.5"/>
  </joint>
  <link name="lift">
    <inertial><mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="../meshes/cube.stl" scale="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <joint name="lift_joint" type="prismatic">
    <parent link="base"/><child link="lift"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5" effort="80" velocity="0.3"/>
  </joint>
  <link name="pan">
    <inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="pan_joint" type="continuous">
    <parent link="lift"/><child link="pan"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit effort="5" velocity="1.0"/>
  </joint>
  <link name="tilt">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.3"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <joint name="tilt_joint" type="revolute">
    <parent link="pan"/><child link="tilt"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="5" velocity="1.0"/>
  </joint>
</robot>

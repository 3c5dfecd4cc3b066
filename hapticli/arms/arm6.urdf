<?xml version="1.0"?>
<!-- The 6-DOF table-top arm (hapticli/arms/arm6.toml) as a URDF: the same joints, limits and geometry,
     with a tool flange between the last joint and the fingertip as real arms' URDFs have (the two fixed
     joints add up to arm6.toml's [tip]). Link names are those of the sessions' /tf frames. -->
<robot name="arm6">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base"/>
  <joint name="base_yaw" type="revolute">
    <parent link="base"/>
    <child link="base_yaw_link"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="1.5" effort="20"/>
  </joint>
  <link name="base_yaw_link"/>
  <joint name="shoulder" type="revolute">
    <parent link="base_yaw_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="2.6" velocity="1.5" effort="20"/>
  </joint>
  <link name="shoulder_link"/>
  <joint name="elbow" type="revolute">
    <parent link="shoulder_link"/>
    <child link="elbow_link"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="1.5" effort="10"/>
  </joint>
  <link name="elbow_link"/>
  <joint name="wrist_1" type="revolute">
    <parent link="elbow_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0.22 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="1.5" effort="5"/>
  </joint>
  <link name="wrist_1_link"/>
  <joint name="wrist_2" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" velocity="1.5" effort="5"/>
  </joint>
  <link name="wrist_2_link"/>
  <joint name="wrist_3" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.1" upper="3.1" velocity="1.5" effort="5"/>
  </joint>
  <link name="wrist_3_link"/>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0.02 0 0" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>
  <!-- the fingertip frame: +z along the finger (the last link's x axis) -->
  <joint name="fingertip_joint" type="fixed">
    <parent link="flange"/>
    <child link="fingertip"/>
    <origin xyz="0.03 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="fingertip"/>
</robot>

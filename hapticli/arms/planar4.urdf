<?xml version="1.0"?>
<!-- The paper's planar 4-DOF arm (hapticli/arms/planar4.toml) as a URDF: the same joints, limits and
     geometry. Link names are those of the sessions' /tf frames (base, <joint>_link, fingertip). -->
<robot name="planar4">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="2.6" velocity="1.5" effort="5"/>
  </joint>
  <link name="shoulder_link"/>
  <joint name="elbow" type="revolute">
    <parent link="shoulder_link"/>
    <child link="elbow_link"/>
    <origin xyz="0.16 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="1.5" effort="5"/>
  </joint>
  <link name="elbow_link"/>
  <joint name="wrist" type="revolute">
    <parent link="elbow_link"/>
    <child link="wrist_link"/>
    <origin xyz="0.14 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="1.5" effort="5"/>
  </joint>
  <link name="wrist_link"/>
  <joint name="finger" type="revolute">
    <parent link="wrist_link"/>
    <child link="finger_link"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="1.5" effort="5"/>
  </joint>
  <link name="finger_link"/>
  <!-- the fingertip frame: +z along the finger (the last link's x axis) -->
  <joint name="fingertip_joint" type="fixed">
    <parent link="finger_link"/>
    <child link="fingertip"/>
    <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="fingertip"/>
</robot>

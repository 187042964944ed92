<?xml version="1.0"?>
<robot name="capture_stage">
  <link name="stage_base">
    <inertial><origin xyz="0.5 0 -0.0025" rpy="0 0 0"/><mass value="5"/><inertia ixx="0.001515" ixy="0" ixz="0" iyy="0.337515" iyz="0" izz="0.339"/></inertial>
    <visual><origin xyz="0.5 0 -0.0025" rpy="0 0 0"/><geometry><box size="0.9 0.06 0.006"/></geometry><material name="stage_base_mat"><color rgba="0.2 0.2 0.22 1"/></material></visual>
  </link>
  <link name="carriage_x">
    <inertial><origin xyz="0 0 0.003" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.0675013" ixy="0" ixz="0" iyy="0.000534667" iyz="0" izz="0.0680333"/></inertial>
    <visual><origin xyz="0 0 0.003" rpy="0 0 0"/><geometry><box size="0.08 0.9 0.004"/></geometry><material name="carriage_x_mat"><color rgba="0.3 0.3 0.33 1"/></material></visual>
  </link>
  <joint name="stage_x" type="prismatic">
    <parent link="stage_base"/><child link="carriage_x"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="0.05" upper="0.95" effort="1000" velocity="1"/>
  </joint>
  <link name="carriage_y">
    <inertial><origin xyz="0 0 0.01" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0.000108333" ixy="0" ixz="0" iyy="0.000108333" iyz="0" izz="0.000208333"/></inertial>
    <visual><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.01"/></geometry><material name="carriage_y_mat"><color rgba="0.35 0.35 0.38 1"/></material></visual>
  </link>
  <joint name="stage_y" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-0.45" upper="0.45" effort="1000" velocity="1"/>
  </joint>
  <link name="workpiece">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2"/><inertia ixx="0.0102" ixy="0" ixz="0" iyy="0.00486667" iyz="0" izz="0.0138667"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.16 0.24 0.06"/></geometry><material name="workpiece_mat"><color rgba="0.95 0.55 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.16 0.24 0.06"/></geometry></collision>
  </link>
  <joint name="bearing" type="continuous">
    <parent link="carriage_y"/><child link="workpiece"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="handle_left">
    <inertial><origin xyz="0 0 0.025" rpy="0 0 0"/><mass value="0.2"/><inertia ixx="4.83333e-05" ixy="0" ixz="0" iyy="0.000123333" iyz="0" izz="8.83333e-05"/></inertial>
    <visual><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><box size="0.07 0.02 0.05"/></geometry><material name="handle_left_mat"><color rgba="0.15 0.35 0.9 1"/></material></visual>
    <collision><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><box size="0.07 0.02 0.05"/></geometry></collision>
  </link>
  <joint name="handle_left_mount" type="fixed">
    <parent link="workpiece"/><child link="handle_left"/>
    <origin xyz="0 0.08 0.03" rpy="0 0 0"/>
  </joint>
  <link name="handle_right">
    <inertial><origin xyz="0 0 0.025" rpy="0 0 0"/><mass value="0.2"/><inertia ixx="4.83333e-05" ixy="0" ixz="0" iyy="0.000123333" iyz="0" izz="8.83333e-05"/></inertial>
    <visual><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><box size="0.07 0.02 0.05"/></geometry><material name="handle_right_mat"><color rgba="0.15 0.75 0.3 1"/></material></visual>
    <collision><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><box size="0.07 0.02 0.05"/></geometry></collision>
  </link>
  <joint name="handle_right_mount" type="fixed">
    <parent link="workpiece"/><child link="handle_right"/>
    <origin xyz="0 -0.08 0.03" rpy="0 0 0"/>
  </joint>
</robot>

<?xml version="1.0"?>
<robot name="piper_x">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.9"/><inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0015"/></inertial>
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry><material name="base_link_mat"><color rgba="0.25 0.25 0.28 1"/></material></visual>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 -0.005" rpy="0 0 0"/><mass value="0.8"/><inertia ixx="0.000593333" ixy="0" ixz="0" iyy="0.000593333" iyz="0" izz="0.000853333"/></inertial>
    <visual><origin xyz="0 0 -0.005" rpy="0 0 0"/><geometry><box size="0.08 0.08 0.05"/></geometry><material name="link1_mat"><color rgba="0.85 0.85 0.88 1"/></material></visual>
    <collision><origin xyz="0 0 -0.005" rpy="0 0 0"/><geometry><box size="0.08 0.08 0.05"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.142515 0 0" rpy="0 0 0"/><mass value="0.9"/><inertia ixx="0.000375" ixy="0" ixz="0" iyy="0.0078675" iyz="0" izz="0.0078675"/></inertial>
    <visual><origin xyz="0.142515 0 0" rpy="0 0 0"/><geometry><box size="0.32 0.05 0.05"/></geometry><material name="link2_mat"><color rgba="0.85 0.85 0.88 1"/></material></visual>
    <collision><origin xyz="0.142515 0 0" rpy="0 0 0"/><geometry><box size="0.32 0.05 0.05"/></geometry></collision>
  </link>
  <link name="link3">
    <inertial><origin xyz="-0.01099 -0.125375 0" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0.00312188" ixy="0" ixz="0" iyy="0.00016875" iyz="0" izz="0.00312188"/></inertial>
    <visual><origin xyz="-0.01099 -0.125375 0" rpy="0 0 0"/><geometry><box size="0.045 0.27 0.045"/></geometry><material name="link3_mat"><color rgba="0.25 0.25 0.28 1"/></material></visual>
    <collision><origin xyz="-0.01099 -0.125375 0" rpy="0 0 0"/><geometry><box size="0.045 0.27 0.045"/></geometry></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.25"/><inertia ixx="0.000104167" ixy="0" ixz="0" iyy="0.000104167" iyz="0" izz="0.000104167"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.05"/></geometry><material name="link4_mat"><color rgba="0.85 0.85 0.88 1"/></material></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.05"/></geometry></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 -0.045 0" rpy="0 0 0"/><mass value="0.25"/><inertia ixx="0.000175521" ixy="0" ixz="0" iyy="8.4375e-05" iyz="0" izz="0.000175521"/></inertial>
    <visual><origin xyz="0 -0.045 0" rpy="0 0 0"/><geometry><box size="0.045 0.08 0.045"/></geometry><material name="link5_mat"><color rgba="0.25 0.25 0.28 1"/></material></visual>
    <collision><origin xyz="0 -0.045 0" rpy="0 0 0"/><geometry><box size="0.045 0.08 0.045"/></geometry></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 -0.01" rpy="0 0 0"/><mass value="0.15"/><inertia ixx="3.625e-05" ixy="0" ixz="0" iyy="3.625e-05" iyz="0" izz="6.25e-05"/></inertial>
    <visual><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.02"/></geometry><material name="link6_mat"><color rgba="0.85 0.85 0.88 1"/></material></visual>
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.02"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 -0 0.123" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="-2.6179" upper="2.6179" effort="30" velocity="5"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5708 -0.10088 -3.14159"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="0" upper="3.14" effort="40" velocity="5"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.28503 -0 0" rpy="-0 0 -1.75894"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="-2.967" upper="0" effort="30" velocity="5"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="-0.02198 -0.25075 1.5354e-17" rpy="1.5708 -0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="-1.745" upper="1.745" effort="8" velocity="5"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="-1.22" upper="1.22" effort="8" velocity="5"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 -0.091 5.57214e-18" rpy="1.5708 -0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0"/>
    <limit lower="-2.0944" upper="2.0944" effort="5" velocity="3"/>
  </joint>
  <link name="gripper_base">
    <inertial><origin xyz="0 0 0.02" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.0003425" ixy="0" ixz="0" iyy="0.0001025" iyz="0" izz="0.000365"/></inertial>
    <visual><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><box size="0.05 0.11 0.04"/></geometry><material name="gripper_base_mat"><color rgba="0.12 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><box size="0.05 0.11 0.04"/></geometry></collision>
  </link>
  <joint name="gripper_mount" type="fixed">
    <parent link="link6"/><child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tcp">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="1.66667e-08" ixy="0" ixz="0" iyy="1.66667e-08" iyz="0" izz="1.66667e-08"/></inertial>
  </link>
  <joint name="tcp_mount" type="fixed">
    <parent link="gripper_base"/><child link="tcp"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0 0.006 0.025" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1.10167e-05" ixy="0" ixz="0" iyy="1.24333e-05" iyz="0" izz="2.61667e-06"/></inertial>
    <visual><origin xyz="0 0.006 0.025" rpy="0 0 0"/><geometry><box size="0.022 0.012 0.05"/></geometry><material name="finger_left_mat"><color rgba="0.45 0.45 0.5 1"/></material></visual>
    <collision><origin xyz="0 0.006 0.025" rpy="0 0 0"/><geometry><box size="0.022 0.012 0.05"/></geometry></collision>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="gripper_base"/><child link="finger_left"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.05"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="0 -0.006 0.025" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1.10167e-05" ixy="0" ixz="0" iyy="1.24333e-05" iyz="0" izz="2.61667e-06"/></inertial>
    <visual><origin xyz="0 -0.006 0.025" rpy="0 0 0"/><geometry><box size="0.022 0.012 0.05"/></geometry><material name="finger_right_mat"><color rgba="0.45 0.45 0.5 1"/></material></visual>
    <collision><origin xyz="0 -0.006 0.025" rpy="0 0 0"/><geometry><box size="0.022 0.012 0.05"/></geometry></collision>
  </link>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="gripper_base"/><child link="finger_right"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.05"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!-- HRP-2 right arm, 6 revolute joints, chest-fixed base at the shoulder centre.
     Frames: x forward, y to the robot's left, z up; at q = 0 the arm hangs straight down.
     Dimensions, joint ranges, masses and inertias: see models/README.md (sources and estimates). -->
<robot name="hrp2_right_arm">
  <link name="shoulder_base"/>

  <link name="shoulder_pitch_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000695" iyy="0.000695" izz="0.00075" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_SHOULDER_P" type="revolute">
    <parent link="shoulder_base"/>
    <child link="shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="1.0472" effort="100" velocity="3.0"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>

  <link name="shoulder_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000695" iyy="0.000695" izz="0.00075" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_SHOULDER_R" type="revolute">
    <parent link="shoulder_pitch_link"/>
    <child link="shoulder_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.6581" upper="0.1745" effort="100" velocity="3.0"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.01029" iyy="0.01029" izz="0.00182" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_SHOULDER_Y" type="revolute">
    <parent link="shoulder_roll_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6057" upper="1.6057" effort="100" velocity="3.0"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>

  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="1.1"/>
      <inertia ixx="0.00617" iyy="0.00617" izz="0.00088" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_ELBOW_P" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3911" upper="0.0" effort="100" velocity="3.0"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>

  <link name="wrist_yaw_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000154" iyy="0.000154" izz="0.000184" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_WRIST_Y" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_yaw_link"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6057" upper="1.6057" effort="50" velocity="3.0"/>
    <dynamics damping="0.02" friction="0"/>
  </joint>

  <link name="hand_link">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000454" iyy="0.000683" izz="0.000304" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="R_WRIST_P" type="revolute">
    <parent link="wrist_yaw_link"/>
    <child link="hand_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="50" velocity="3.0"/>
    <dynamics damping="0.02" friction="0"/>
  </joint>

  <link name="palm"/>
  <joint name="PALM_FIXED" type="fixed">
    <parent link="hand_link"/>
    <child link="palm"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
  </joint>
</robot>

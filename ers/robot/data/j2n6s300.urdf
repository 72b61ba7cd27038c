<?xml version="1.0"?>
<!--
  Kinova JACO2 j2n6s300 (6-DOF, curved 60-degree wrist, 3-finger hand) for the ERS project.
  Written from /work/shared/JACO2_FACTS.md (values taken from Kinovarobotics/kinova-ros
  j2n6s300.xacro @ 924781d3): joint origins/limits (sheet section 1), collision primitives
  (section 5), masses (section 7).  Units: metres, radians, kg, N m, rad/s.
  Differences from the upstream URDF:
  * root link is j2n6s300_link_base (no world/root links);
  * collision and visual geometry are primitive cylinders/boxes that enclose the meshes;
  * joint 5 is revolute, limited to 65 deg .. 295 deg (sheet section 8, kinova-ros issue #444);
  * fingers are fixed at the open hand (proximal and distal angles 0);
  * inertia tensors are those of the collision primitives with the upstream link masses.
-->
<robot name="j2n6s300">
  <link name="j2n6s300_link_base">
    <inertial>
      <origin xyz="0 0 0.0784" rpy="0 0 0"/>
      <mass value="0.46784"/>
      <inertia ixx="0.00125338" ixy="0" ixz="0" iyy="0.00125338" iyz="0" izz="0.0005848"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0784" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.157"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0784" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.157"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_1">
    <inertial>
      <origin xyz="0 0 -0.0742" rpy="0 0 0"/>
      <mass value="0.7477"/>
      <inertia ixx="0.00232952" ixy="0" ixz="0" iyy="0.00232952" iyz="0" izz="0.000972384"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0742" rpy="0 0 0"/>
      <geometry><cylinder radius="0.051" length="0.172"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0742" rpy="0 0 0"/>
      <geometry><cylinder radius="0.051" length="0.172"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_2">
    <inertial>
      <origin xyz="0 -0.2033 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <mass value="0.99"/>
      <inertia ixx="0.0208666" ixy="0" ixz="0" iyy="0.0208666" iyz="0" izz="0.00114048"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.2033 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.048" length="0.496"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.2033 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.048" length="0.496"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_3">
    <inertial>
      <origin xyz="0 0.0813 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <mass value="0.6763"/>
      <inertia ixx="0.00396853" ixy="0" ixz="0" iyy="0.00396853" iyz="0" izz="0.000779098"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0813 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.048" length="0.252"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.0813 -0.0070" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.048" length="0.252"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_4">
    <inertial>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <mass value="0.426367"/>
      <inertia ixx="0.000615816" ixy="0" ixz="0" iyy="0.000615816" iyz="0" izz="0.000291848"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <geometry><cylinder radius="0.037" length="0.115"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <geometry><cylinder radius="0.037" length="0.115"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_5">
    <inertial>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <mass value="0.426367"/>
      <inertia ixx="0.000615816" ixy="0" ixz="0" iyy="0.000615816" iyz="0" izz="0.000291848"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <geometry><cylinder radius="0.037" length="0.115"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.014 -0.0295" rpy="2.618 0 0"/>
      <geometry><cylinder radius="0.037" length="0.115"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_6">
    <inertial>
      <origin xyz="0 0.002 -0.0605" rpy="0 0 0"/>
      <mass value="0.99"/>
      <inertia ixx="0.00217511" ixy="0" ixz="0" iyy="0.00197711" iyz="0" izz="0.00165594"/>
    </inertial>
    <visual>
      <origin xyz="0 0.002 -0.0605" rpy="0 0 0"/>
      <geometry><box size="0.094 0.106 0.123"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.002 -0.0605" rpy="0 0 0"/>
      <geometry><box size="0.094 0.106 0.123"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_end_effector">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>
  <link name="j2n6s300_link_finger_1">
    <inertial>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.04261e-06" ixy="0" ixz="0" iyy="3.26154e-06" iyz="0" izz="3.40708e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_finger_tip_1">
    <inertial>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="7.76608e-07" ixy="0" ixz="0" iyy="2.8095e-06" iyz="0" izz="2.71971e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_finger_2">
    <inertial>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.04261e-06" ixy="0" ixz="0" iyy="3.26154e-06" iyz="0" izz="3.40708e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_finger_tip_2">
    <inertial>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="7.76608e-07" ixy="0" ixz="0" iyy="2.8095e-06" iyz="0" izz="2.71971e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_finger_3">
    <inertial>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.04261e-06" ixy="0" ixz="0" iyy="3.26154e-06" iyz="0" izz="3.40708e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0217 -0.0081 0" rpy="0 0 0"/>
      <geometry><box size="0.0581 0.0267 0.0232"/></geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_finger_tip_3">
    <inertial>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="7.76608e-07" ixy="0" ixz="0" iyy="2.8095e-06" iyz="0" izz="2.71971e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0171 -0.0046 0" rpy="0 0 0"/>
      <geometry><box size="0.0534 0.0203 0.0228"/></geometry>
    </collision>
  </link>
  <joint name="j2n6s300_joint_1" type="continuous">
    <parent link="j2n6s300_link_base"/>
    <child link="j2n6s300_link_1"/>
    <origin xyz="0 0 0.15675" rpy="0 3.1415926535897931 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="0.62832"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="j2n6s300_joint_2" type="revolute">
    <parent link="j2n6s300_link_1"/>
    <child link="j2n6s300_link_2"/>
    <origin xyz="0 0.0016 -0.11875" rpy="-1.5707963267948966 0 3.1415926535897931"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" velocity="0.62832" lower="0.820305" upper="5.462881"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="j2n6s300_joint_3" type="revolute">
    <parent link="j2n6s300_link_2"/>
    <child link="j2n6s300_link_3"/>
    <origin xyz="0 -0.410 0" rpy="0 3.1415926535897931 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="0.62832" lower="0.331613" upper="5.951573"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="j2n6s300_joint_4" type="continuous">
    <parent link="j2n6s300_link_3"/>
    <child link="j2n6s300_link_4"/>
    <origin xyz="0 0.2073 -0.0114" rpy="-1.5707963267948966 0 3.1415926535897931"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.83776"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="j2n6s300_joint_5" type="revolute">
    <parent link="j2n6s300_link_4"/>
    <child link="j2n6s300_link_5"/>
    <origin xyz="0 -0.03703 -0.06414" rpy="1.0471975511965976 0 3.1415926535897931"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.83776" lower="1.134464" upper="5.148721"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="j2n6s300_joint_6" type="continuous">
    <parent link="j2n6s300_link_5"/>
    <child link="j2n6s300_link_6"/>
    <origin xyz="0 -0.03703 -0.06414" rpy="1.0471975511965976 0 3.1415926535897931"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.83776"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <!-- Fixed joints after the six arm joints, so that pybullet joint indices 0..5 are joints 1..6. -->
  <joint name="j2n6s300_joint_end_effector" type="fixed">
    <parent link="j2n6s300_link_6"/>
    <child link="j2n6s300_end_effector"/>
    <origin xyz="0 0 -0.1600" rpy="3.1415926535897931 0 1.5707963267948966"/>
  </joint>
  <!-- finger 1: upstream revolute joint_finger_1 (0..1.51 rad), fixed here at 0 (open) -->
  <joint name="j2n6s300_joint_finger_1" type="fixed">
    <parent link="j2n6s300_link_6"/>
    <child link="j2n6s300_link_finger_1"/>
    <origin xyz="0.00279 0.03126 -0.11467" rpy="-1.70479 0.64761 1.67317"/>
  </joint>
  <!-- upstream revolute joint_finger_tip_1 (0..2 rad), fixed here at 0 -->
  <joint name="j2n6s300_joint_finger_tip_1" type="fixed">
    <parent link="j2n6s300_link_finger_1"/>
    <child link="j2n6s300_link_finger_tip_1"/>
    <origin xyz="0.044 -0.003 0" rpy="0 0 0"/>
  </joint>
  <!-- finger 2: upstream revolute joint_finger_2 (0..1.51 rad), fixed here at 0 (open) -->
  <joint name="j2n6s300_joint_finger_2" type="fixed">
    <parent link="j2n6s300_link_6"/>
    <child link="j2n6s300_link_finger_2"/>
    <origin xyz="0.02226 -0.02707 -0.11482" rpy="-1.5708 0.64926 -1.38614"/>
  </joint>
  <!-- upstream revolute joint_finger_tip_2 (0..2 rad), fixed here at 0 -->
  <joint name="j2n6s300_joint_finger_tip_2" type="fixed">
    <parent link="j2n6s300_link_finger_2"/>
    <child link="j2n6s300_link_finger_tip_2"/>
    <origin xyz="0.044 -0.003 0" rpy="0 0 0"/>
  </joint>
  <!-- finger 3: upstream revolute joint_finger_3 (0..1.51 rad), fixed here at 0 (open) -->
  <joint name="j2n6s300_joint_finger_3" type="fixed">
    <parent link="j2n6s300_link_6"/>
    <child link="j2n6s300_link_finger_3"/>
    <origin xyz="-0.02226 -0.02707 -0.11482" rpy="-1.5708 0.64926 -1.75545"/>
  </joint>
  <!-- upstream revolute joint_finger_tip_3 (0..2 rad), fixed here at 0 -->
  <joint name="j2n6s300_joint_finger_tip_3" type="fixed">
    <parent link="j2n6s300_link_finger_3"/>
    <child link="j2n6s300_link_finger_tip_3"/>
    <origin xyz="0.044 -0.003 0" rpy="0 0 0"/>
  </joint>
</robot>

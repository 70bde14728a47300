<?xml version="1.0"?>
<!--
The paper's 2-DOF planar direct-drive arm (horizontal plane), shipped with kvs-core
(generated from kvs_core::presets::planar2). Links 0.30 m and 0.25 m, masses 3.0 and 1.5 kg, rotor
inertias 1e-2 and 2.5e-3 kg m^2, gear ratio 1 (direct drive), motor torque limits 15 and 5 N m.
-->
<robot name="planar2">
  <link name="base_link"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0.15 0.0 0.0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0012500000000000002" ixy="0.0" ixz="0.0" iyy="0.023124999999999993" iyz="0.0" izz="0.023124999999999993"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="15.0" velocity="6.0"/>
    <dynamics damping="0.5" friction="0.2"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.125 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0004" ixy="0.0" ixz="0.0" iyy="0.008012499999999999" iyz="0.0" izz="0.008012499999999999"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.3 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="5.0" velocity="6.0"/>
    <dynamics damping="0.5" friction="0.2"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool0_fixed" type="fixed">
    <parent link="link_2"/>
    <child link="tool0"/>
    <origin xyz="0.25 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <transmission name="joint_1_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1"/>
    <actuator name="joint_1_motor">
      <mechanicalReduction>1.0</mechanicalReduction>
      <rotorInertia>0.01</rotorInertia>
      <motorTorqueLimit>15.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_2_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2"/>
    <actuator name="joint_2_motor">
      <mechanicalReduction>1.0</mechanicalReduction>
      <rotorInertia>0.0025</rotorInertia>
      <motorTorqueLimit>5.0</motorTorqueLimit>
    </actuator>
  </transmission>
</robot>

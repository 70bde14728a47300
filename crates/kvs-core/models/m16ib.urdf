<?xml version="1.0"?>
<!--
FANUC M-16iB/20-like 6-DOF arm shipped with kvs-core (generated from kvs_core::presets::m16ib;
regenerate by running the urdf test of kvs-core with KVS_WRITE_MODELS=1).

Geometry: public M-16iB/20 data (shoulder z 0.525 m, a1 0.150 m, upper arm 0.770 m, elbow offset
0.100 m, forearm 0.740 m, wrist point to flange 0.100 m, spherical wrist). Velocity limits are the
data-sheet values (rad/s, joint side); motor torque limits 4, 4, 2, 2, 1, 1 N m (motor side, the
paper's) are in <motorTorqueLimit>; <limit effort> is the joint-side equivalent (gear ratio x motor limit).

Not public, chosen to be plausible: masses 60/30/25/10/4/1 kg (boxes about the COM sized like the
castings; no J2 balancer), gear ratios 120/160/120/80/80/50 (motor speed <= 4700 rpm at the velocity
limits), rotor inertias 2e-4 (J1-J3) and 5e-5 kg m^2 (J4-J6), friction a few percent of the joint
torque limits. Gravity at the scenario poses needs at most ~60 % of the motor limits, so the limits
bite only in dynamic phases. See the kvs_core::presets docs for the full reasoning.
-->
<robot name="m16ib">
  <link name="base_link"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0.05 0.0 0.3" rpy="0 0 0"/>
      <mass value="60.0"/>
      <inertia ixx="2.5250000000000012" ixy="0.0" ixz="0.0" iyy="2.7625" iyz="0.0" izz="2.2625"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="480.0" velocity="2.88"/>
    <dynamics damping="25.0" friction="15.0"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0 0.0 0.385" rpy="0 0 0"/>
      <mass value="30.0"/>
      <inertia ixx="2.125" ixy="0.0" ixz="0.0" iyy="2.106" iyz="0.0" izz="0.18100000000000002"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.15 0.0 0.525" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-1.7453292519943295" upper="2.792526803190927" effort="640.0" velocity="2.88"/>
    <dynamics damping="25.0" friction="15.0"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.08 0.0 0.08" rpy="0 0 0"/>
      <mass value="25.0"/>
      <inertia ixx="0.31770833333333326" ixy="0.0" ixz="0.0" iyy="0.5208333333333333" iyz="0.0" izz="0.46354166666666674"/>
    </inertial>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.0 0.0 0.77" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-2.9670597283903604" upper="3.3161255787892263" effort="240.0" velocity="3.05"/>
    <dynamics damping="20.0" friction="12.0"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0.2 0.0 0.0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.03266666666666667" ixy="0.0" ixz="0.0" iyy="0.14966666666666667" iyz="0.0" izz="0.14966666666666667"/>
    </inertial>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.34 0.0 0.1" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-3.490658503988659" upper="3.490658503988659" effort="160.0" velocity="6.11"/>
    <dynamics damping="4.0" friction="5.0"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0.03 0.0 0.0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.006666666666666668" ixy="0.0" ixz="0.0" iyy="0.008133333333333336" iyz="0.0" izz="0.008133333333333336"/>
    </inertial>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.4 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-2.443460952792061" upper="2.443460952792061" effort="80.0" velocity="5.93"/>
    <dynamics damping="4.0" friction="4.0"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0.02 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001666666666666667" ixy="0.0" ixz="0.0" iyy="0.0009666666666666669" iyz="0.0" izz="0.0009666666666666669"/>
    </inertial>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.1 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-4.71238898038469" upper="4.71238898038469" effort="50.0" velocity="9.08"/>
    <dynamics damping="2.0" friction="2.0"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool0_fixed" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0.0 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
  </joint>
  <transmission name="joint_1_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1"/>
    <actuator name="joint_1_motor">
      <mechanicalReduction>120.0</mechanicalReduction>
      <rotorInertia>0.0002</rotorInertia>
      <motorTorqueLimit>4.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_2_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2"/>
    <actuator name="joint_2_motor">
      <mechanicalReduction>160.0</mechanicalReduction>
      <rotorInertia>0.0002</rotorInertia>
      <motorTorqueLimit>4.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_3_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_3"/>
    <actuator name="joint_3_motor">
      <mechanicalReduction>120.0</mechanicalReduction>
      <rotorInertia>0.0002</rotorInertia>
      <motorTorqueLimit>2.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_4_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_4"/>
    <actuator name="joint_4_motor">
      <mechanicalReduction>80.0</mechanicalReduction>
      <rotorInertia>5e-5</rotorInertia>
      <motorTorqueLimit>2.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_5_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_5"/>
    <actuator name="joint_5_motor">
      <mechanicalReduction>80.0</mechanicalReduction>
      <rotorInertia>5e-5</rotorInertia>
      <motorTorqueLimit>1.0</motorTorqueLimit>
    </actuator>
  </transmission>
  <transmission name="joint_6_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_6"/>
    <actuator name="joint_6_motor">
      <mechanicalReduction>50.0</mechanicalReduction>
      <rotorInertia>5e-5</rotorInertia>
      <motorTorqueLimit>1.0</motorTorqueLimit>
    </actuator>
  </transmission>
</robot>

<?xml version="1.0"?>
<!--
  reacher: the planar two-link arm of the DeLaN character data (Lutter et al., ICLR 2019).

  The arm moves in the vertical x-z plane under standard gravity (9.81 m/s^2 along -z).
  Both joints turn about -y, so a positive angle lifts the link:
    q1: angle of link 1 from the horizontal +x axis [rad] (q1 = 0 is horizontal),
    q2: angle of link 2 relative to link 1 [rad].
  The inertial parameters are chosen so that this URDF reproduces the reference data exactly:
    H11 = 1.37272916... + cos q2,  H12 = 0.51761458... + 0.5 cos q2,  H22 = 0.51761458...,
    g1  = 2.625 cos q1 + 1.5 cos(q1 + q2),  g2 = 1.5 cos(q1 + q2)   [N m].
  With g = 9.81 m/s^2 this fixes l1 = g/3 = 3.27 m and m2 lc2 = 1.5 / g; we take lc2 = 2.0 m
  (link 2 of length 4.0 m), which leaves every link physically valid (positive mass, positive
  definite rotational inertia satisfying the triangle inequality).
  Units: m, kg, kg m^2, rad, N m, rad/s.
-->
<robot name="reacher">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="30.0" velocity="10.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1.635 0 0" rpy="0 0 0"/>
      <mass value="0.010754799913961598"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.00886458333333335" iyz="0" izz="0.00886458333333335"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="3.27 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9" upper="2.9" effort="15.0" velocity="10.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="2.0 0 0" rpy="0 0 0"/>
      <mass value="0.0764525993883792"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.21180418577981652" iyz="0" izz="0.21180418577981652"/>
    </inertial>
  </link>

  <joint name="pen_joint" type="fixed">
    <parent link="link2"/>
    <child link="pen"/>
    <origin xyz="4.0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="pen"/>

</robot>

<?xml version="1.0"?>
<!--
  cartpole: a cart on a horizontal rail and a passive pole swinging in the rail's vertical plane.

  Coordinates q = [x, theta]:
    x:     cart position along the rail (+x) [m], 0 at the rail's centre, rail limits +-3 m;
    theta: pole angle [rad] about +y; theta = 0 is UPRIGHT (pole along +z) and theta = pi (or -pi)
           hangs straight down. The pole tip is at (x + l sin theta, 0, l cos theta).
  Masses and lengths: cart M = 1.0 kg; pole m = 0.2 kg, a uniform rod of length l = 1.0 m
  (centre of mass 0.5 m from the hinge, inertia m l^2 / 12 about it).
  Only the cart is actuated: u = F, the horizontal force on the
  cart [N], limited to +-20 N. The pole joint is passive: its generalized force is always zero.
  The pole's revolute limits (+-10 rad) only leave room for swing-ups and full revolutions.
  Textbook equations of motion (l_c = 0.5 m, I = m l^2 / 12):
    (M + m) x'' + m l_c cos(theta) theta'' - m l_c sin(theta) theta'^2 = F
    m l_c cos(theta) x'' + (I + m l_c^2) theta'' - m g l_c sin(theta) = 0
-->
<robot name="cartpole">
  <link name="rail"/>

  <joint name="slider" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="20.0" velocity="10.0"/>
  </joint>

  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <!-- a 0.4 m x 0.2 m x 0.2 m box -->
      <inertia ixx="0.006666666666666667" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="0.016666666666666666"/>
    </inertial>
  </link>

  <joint name="pole_hinge" type="revolute">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-10.0" upper="10.0" effort="0.0" velocity="30.0"/>
  </joint>

  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.016666666666666666" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="1e-06"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="pole"/>
    <child link="tip"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>

  <!-- sysid reads this element: the joints named here carry no actuator (B has no column for them). -->
  <passive joint="pole_hinge"/>

  <transmission name="slider_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="slider"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="cart_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>

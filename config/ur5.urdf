<?xml version="1.0"?>
<!--
  UR5 (CB3 / e-Series share the kinematics) built from Universal Robots' published standard DH
  parameters: d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m,
  alpha = (pi/2, 0, 0, pi/2, -pi/2, 0).

  Link frames. DH frame i follows from frame i-1 by Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). A URDF
  joint applies its fixed <origin> first and then the rotation, so here the frame of the link moved
  by joint i is DH frame i-1 turned by theta_i about its z axis (the joint-i axis):
    link_i = dh_frame_{i-1} * Rz(theta_i),   joint i origin = Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1}),
  that is xyz = "a_{i-1} 0 d_{i-1}", rpy = "alpha_{i-1} 0 0", axis z for every joint, and tool0 (the
  flange, DH frame 6) = wrist_3_link * Tz(d6). Every joint axis is its link's z axis and tool0
  equals the DH flange exactly, so k's FK of this file equals Ur5Kinematics::flange_in_base.
  base_link is the UR base frame (DH frame 0; the controller's "base", not ur_description's
  base_link, which is turned by pi about z).

  Limits: +-2 pi rad on every joint, 180 deg/s = pi rad/s on every joint (UR5 CB3 technical
  specifications), effort 150 N m (base, shoulder, elbow) and 28 N m (wrists) as in
  ur_description's ur5 joint_limits.yaml.

  Collision geometry (metres, in the link frames above), conservative primitives sized from the
  UR5 CB3 technical drawing and user manual: base footprint diameter 149 mm; shoulder and elbow
  joint housings about 120 mm across (radius 0.06); upper-arm and forearm tubes about 85 and
  75 mm; wrist housings about 90 mm across (radius 0.045). Offsets along the joint axes from
  ur_description's ur5 physical parameters: the upper arm runs 0.13585 m out along the shoulder
  axis from the base axis, the forearm 0.13585 - 0.1197 = 0.01615 m, wrist 1 sits at d4 = 0.10915 m.
  URDF capsules: "length" is the cylindrical part between the two hemispherical caps.
-->
<robot name="ur5">
  <link name="base_link">
    <!-- base mount, diameter 149 mm, up to the shoulder housing -->
    <collision name="base">
      <origin xyz="0 0 0.043" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.086"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <!-- joint 1 housing around the base axis, from 5 cm above the mount (it turns on the base)
         to 6 cm above the shoulder axis at height d1 -->
    <collision name="shoulder_pan_housing">
      <origin xyz="0 0 0.0995795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.099159"/></geometry>
    </collision>
    <!-- joint 2 housing along the shoulder axis (-y of this frame), out to the upper arm -->
    <collision name="shoulder_lift_housing">
      <origin xyz="0 -0.0675 0.089159" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.135"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <!-- upper arm from the shoulder axis to the elbow axis at x = a2, 0.13585 m out along z;
         the caps cover both joint housings -->
    <collision name="upper_arm_tube">
      <origin xyz="-0.2125 0 0.13585" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.06" length="0.425"/></geometry>
    </collision>
    <!-- elbow housing joining the upper arm (z = 0.13585) to the forearm (z = 0.01615) -->
    <collision name="elbow_housing">
      <origin xyz="-0.425 0 0.076" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <!-- forearm from the elbow axis to the wrist-1 axis at x = a3, 0.01615 m out along z -->
    <collision name="forearm_tube">
      <origin xyz="-0.196125 0 0.01615" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.05" length="0.39225"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <!-- wrist 1 housing along its axis, out to the wrist-2 axis at z = d4 -->
    <collision name="wrist_1_housing">
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <!-- wrist 2 housing along its axis, out to the wrist-3 axis at z = d5 -->
    <collision name="wrist_2_housing">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <!-- wrist 3 housing and tool flange (diameter 63 mm), ending at the flange face z = d6 -->
    <collision name="wrist_3_housing">
      <origin xyz="0 0 0.05615" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0523"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
</robot>

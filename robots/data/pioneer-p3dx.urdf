<?xml version="1.0"?>
<!--
  Pioneer P3-DX built from primitive shapes (no meshes).

  Frames: x forward, y left, z up. base_link lies on the floor, under the midpoint of the drive axle.
  Figures: wheel radius 0.0975 m, track 0.33 m, axle height = wheel radius, rear caster 0.19 m behind
  the axle, chassis 9 kg, top speed 12.3 rad/s x 0.0975 m = 1.199 m/s.
  Inertias are the solid-body closed forms of each shape:
    box  (a, b, c): ixx = m(b^2 + c^2)/12, iyy = m(a^2 + c^2)/12, izz = m(a^2 + b^2)/12
    cylinder (r, h) along y: ixx = izz = m(3r^2 + h^2)/12, iyy = m r^2/2
    sphere (r): 2 m r^2/5
  Wheel torque limit 4 N m per wheel: a 26 kg robot with payload climbing a 25 % grade needs
  26 x 9.81 x sin(14 deg) x 0.0975 / 2 = 3.0 N m.
  Range sonar ring (range_sonar_0..7): positions and headings of the P3-DX front ring, counted from
  the left (+90 deg) to the right (-90 deg), 0.21 m above the floor.
  Echo sensors: radar_tx / radar_rx 6 cm apart on a riser at the front, boresight +x;
  sonar_emitter 0.50 m above the floor on a mast, ear_left / ear_right 18 mm either side.
-->
<robot name="pioneer-p3dx">
  <link name="base_link"/>

  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="9.0"/>
      <inertia ixx="0.072375" ixy="0" ixz="0" iyy="0.153975" iyz="0" izz="0.183"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.42 0.26 0.17"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.42 0.26 0.17"/></geometry>
    </collision>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_link"/>
    <child link="chassis"/>
    <origin xyz="-0.03 0 0.145" rpy="0 0 0"/>
  </joint>

  <link name="left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00128032291667" ixy="0" ixz="0" iyy="0.0023765625" iyz="0" izz="0.00128032291667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.165 0.0975" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="4.0" velocity="12.3"/>
  </joint>

  <link name="right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00128032291667" ixy="0" ixz="0" iyy="0.0023765625" iyz="0" izz="0.00128032291667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.165 0.0975" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="4.0" velocity="12.3"/>
  </joint>

  <link name="caster">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001125" ixy="0" ixz="0" iyy="0.0001125" iyz="0" izz="0.0001125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0375"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0375"/></geometry>
    </collision>
  </link>
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster"/>
    <origin xyz="-0.19 0 0.0375" rpy="0 0 0"/>
  </joint>

  <link name="sensor_mast">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.00266666666667" ixy="0" ixz="0" iyy="0.00266666666667" iyz="0" izz="0.000106666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.28"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.28"/></geometry>
    </collision>
  </link>
  <joint name="sensor_mast_joint" type="fixed">
    <parent link="base_link"/>
    <child link="sensor_mast"/>
    <origin xyz="0 0 0.37" rpy="0 0 0"/>
  </joint>

  <!-- Echo sensors. Each mount's x axis is its boresight. -->
  <link name="radar_tx"/>
  <joint name="radar_tx_joint" type="fixed">
    <parent link="chassis"/>
    <child link="radar_tx"/>
    <origin xyz="0.18 0.03 0.155" rpy="0 0 0"/>
  </joint>
  <link name="radar_rx"/>
  <joint name="radar_rx_joint" type="fixed">
    <parent link="chassis"/>
    <child link="radar_rx"/>
    <origin xyz="0.18 -0.03 0.155" rpy="0 0 0"/>
  </joint>

  <link name="sonar_emitter"/>
  <joint name="sonar_emitter_joint" type="fixed">
    <parent link="sensor_mast"/>
    <child link="sonar_emitter"/>
    <origin xyz="0.03 0 0.13" rpy="0 0 0"/>
  </joint>
  <link name="ear_left"/>
  <joint name="ear_left_joint" type="fixed">
    <parent link="sonar_emitter"/>
    <child link="ear_left"/>
    <origin xyz="0 0.018 0" rpy="0 0 0"/>
  </joint>
  <link name="ear_right"/>
  <joint name="ear_right_joint" type="fixed">
    <parent link="sonar_emitter"/>
    <child link="ear_right"/>
    <origin xyz="0 -0.018 0" rpy="0 0 0"/>
  </joint>

  <!-- Front range sonar ring, left to right: yaw +90, +50, +30, +10, -10, -30, -50, -90 degrees. -->
  <link name="range_sonar_0"/>
  <joint name="range_sonar_0_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_0"/>
    <origin xyz="0.069 0.136 0.21" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="range_sonar_1"/>
  <joint name="range_sonar_1_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_1"/>
    <origin xyz="0.114 0.119 0.21" rpy="0 0 0.8726646259971648"/>
  </joint>
  <link name="range_sonar_2"/>
  <joint name="range_sonar_2_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_2"/>
    <origin xyz="0.148 0.078 0.21" rpy="0 0 0.5235987755982988"/>
  </joint>
  <link name="range_sonar_3"/>
  <joint name="range_sonar_3_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_3"/>
    <origin xyz="0.166 0.027 0.21" rpy="0 0 0.17453292519943295"/>
  </joint>
  <link name="range_sonar_4"/>
  <joint name="range_sonar_4_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_4"/>
    <origin xyz="0.166 -0.027 0.21" rpy="0 0 -0.17453292519943295"/>
  </joint>
  <link name="range_sonar_5"/>
  <joint name="range_sonar_5_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_5"/>
    <origin xyz="0.148 -0.078 0.21" rpy="0 0 -0.5235987755982988"/>
  </joint>
  <link name="range_sonar_6"/>
  <joint name="range_sonar_6_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_6"/>
    <origin xyz="0.114 -0.119 0.21" rpy="0 0 -0.8726646259971648"/>
  </joint>
  <link name="range_sonar_7"/>
  <joint name="range_sonar_7_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_7"/>
    <origin xyz="0.069 -0.136 0.21" rpy="0 0 -1.5707963267948966"/>
  </joint>
</robot>

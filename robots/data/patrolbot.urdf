<?xml version="1.0"?>
<!--
  PatrolBot-like indoor base built from primitive shapes (no meshes), with a tall sensor mast that
  carries the UWB radar 1.15 m above the floor (Takeuchi, Elfes and Roberts).

  Frames: x forward, y left, z up. base_link lies on the floor, under the midpoint of the drive axle.
  Figures: wheel radius 0.095 m, track 0.41 m, axle height = wheel radius, rear caster 0.24 m behind
  the axle, chassis 40 kg, mast 2 kg, top speed 18.9 rad/s x 0.095 m = 1.7955 m/s.
  Inertias are the solid-body closed forms of each shape:
    box  (a, b, c): ixx = m(b^2 + c^2)/12, iyy = m(a^2 + c^2)/12, izz = m(a^2 + b^2)/12
    cylinder (r, h) along y: ixx = izz = m(3r^2 + h^2)/12, iyy = m r^2/2
    sphere (r): 2 m r^2/5
  Wheel torque limit 8 N m per wheel: an 86 kg robot with payload accelerating at 1 m/s^2 up a 10 %
  grade needs 86 x (1 + 9.81 x 0.0995) x 0.095 / 2 = 8.1 N m; the limit is the nominal continuous rating.
  Range sonar ring (range_sonar_0..7): front ring counted from the left (+90 deg) to the right
  (-90 deg), 0.25 m above the floor.
  Echo sensors: radar_tx / radar_rx 6 cm apart at 1.15 m on the mast, boresight +x;
  sonar_emitter 0.50 m above the floor on the mast, ear_left / ear_right 18 mm either side.
-->
<robot name="patrolbot">
  <link name="base_link"/>

  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="40.0"/>
      <inertia ixx="0.685333333333" ixy="0" ixz="0" iyy="1.46033333333" iyz="0" izz="1.54566666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.59 0.34 0.30"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.59 0.34 0.30"/></geometry>
    </collision>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_link"/>
    <child link="chassis"/>
    <origin xyz="-0.05 0 0.22" rpy="0 0 0"/>
  </joint>

  <link name="left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00246458333333" ixy="0" ixz="0" iyy="0.0045125" iyz="0" izz="0.00246458333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.095" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.095" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.205 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="8.0" velocity="18.9"/>
  </joint>

  <link name="right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00246458333333" ixy="0" ixz="0" iyy="0.0045125" iyz="0" izz="0.00246458333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.095" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.095" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.205 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="8.0" velocity="18.9"/>
  </joint>

  <link name="caster">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000192" ixy="0" ixz="0" iyy="0.000192" iyz="0" izz="0.000192"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster"/>
    <origin xyz="-0.24 0 0.04" rpy="0 0 0"/>
  </joint>

  <link name="sensor_mast">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.115416666667" ixy="0" ixz="0" iyy="0.115416666667" iyz="0" izz="0.0012"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.83"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.83"/></geometry>
    </collision>
  </link>
  <joint name="sensor_mast_joint" type="fixed">
    <parent link="base_link"/>
    <child link="sensor_mast"/>
    <origin xyz="0 0 0.785" rpy="0 0 0"/>
  </joint>

  <!-- Echo sensors. Each mount's x axis is its boresight. -->
  <link name="radar_tx"/>
  <joint name="radar_tx_joint" type="fixed">
    <parent link="sensor_mast"/>
    <child link="radar_tx"/>
    <origin xyz="0.05 0.03 0.365" rpy="0 0 0"/>
  </joint>
  <link name="radar_rx"/>
  <joint name="radar_rx_joint" type="fixed">
    <parent link="sensor_mast"/>
    <child link="radar_rx"/>
    <origin xyz="0.05 -0.03 0.365" rpy="0 0 0"/>
  </joint>

  <link name="sonar_emitter"/>
  <joint name="sonar_emitter_joint" type="fixed">
    <parent link="sensor_mast"/>
    <child link="sonar_emitter"/>
    <origin xyz="0.05 0 -0.285" rpy="0 0 0"/>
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
    <origin xyz="0.10 0.17 0.25" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="range_sonar_1"/>
  <joint name="range_sonar_1_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_1"/>
    <origin xyz="0.19 0.14 0.25" rpy="0 0 0.8726646259971648"/>
  </joint>
  <link name="range_sonar_2"/>
  <joint name="range_sonar_2_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_2"/>
    <origin xyz="0.23 0.09 0.25" rpy="0 0 0.5235987755982988"/>
  </joint>
  <link name="range_sonar_3"/>
  <joint name="range_sonar_3_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_3"/>
    <origin xyz="0.245 0.03 0.25" rpy="0 0 0.17453292519943295"/>
  </joint>
  <link name="range_sonar_4"/>
  <joint name="range_sonar_4_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_4"/>
    <origin xyz="0.245 -0.03 0.25" rpy="0 0 -0.17453292519943295"/>
  </joint>
  <link name="range_sonar_5"/>
  <joint name="range_sonar_5_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_5"/>
    <origin xyz="0.23 -0.09 0.25" rpy="0 0 -0.5235987755982988"/>
  </joint>
  <link name="range_sonar_6"/>
  <joint name="range_sonar_6_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_6"/>
    <origin xyz="0.19 -0.14 0.25" rpy="0 0 -0.8726646259971648"/>
  </joint>
  <link name="range_sonar_7"/>
  <joint name="range_sonar_7_joint" type="fixed">
    <parent link="base_link"/><child link="range_sonar_7"/>
    <origin xyz="0.10 -0.17 0.25" rpy="0 0 -1.5707963267948966"/>
  </joint>
</robot>

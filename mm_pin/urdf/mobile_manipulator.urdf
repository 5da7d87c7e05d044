<?xml version="1.0"?>
<!--
  mm_pin mobile manipulator: a differentially driven platform (two driven wheels, two
  passive ball casters, front and rear) carrying a two-link planar arm with vertical joint axes.

  Single source of truth for the robot. The wheel radius r, half track b, the distance d
  from the axle midpoint G to the arm base F, and the link lengths l1, l2 are read from
  this file by mm_pin; every value and its source is tabulated in docs/model.md (docs/parameters.md).

  Actuator limits (<limit effort velocity>, applied by default: mm_pin.actuators): every drive
  is the prototype's motor, Ktn = 0.0625 N m/A through a 100:1 gear (the authors' Simulink
  models, docs/parameters.md), with a current limit of +/-10 A that is our assumption (no
  source gives the drives' limits): effort 62.5 N m. The velocity is each drive's no-load speed (its
  torque falls linearly to zero there): 10 rad/s at the wheels (1.1 m/s of platform speed)
  and 3 rad/s at the arm joints, our choice (a 10 rad/s no-load speed at this Ktn and gear
  means a 62.5 V supply).

  Frames: base_link has its origin at G (axle midpoint, at axle height), x forward, z up.
  The ground is the plane z = -r of base_link. Wheel joints rotate about +y, so a
  positive wheel rate drives the platform forward.
  Platform (chassis + casters) totals m0 = 40 kg with its centre of mass at G and a yaw
  inertia I0 = 11.525 kg m^2 about G (the authors' Simulink models). The two casters of 0.25 kg sit at
  x = +/-0.35 m, so the chassis' COM is at G and its yaw inertia is I0 less the casters'
  (11.525 - 2 (0.00016 + 0.25 0.35^2) = 11.46343). Planar mass, COM and yaw inertia are
  those of the earlier one-caster layout (0.5 kg at +0.35 m, chassis COM 4.43 mm behind G):
  every planar result is unchanged, while the platform now stands on four points (a single
  caster ahead of an axle under the COM carried 15 N of 421 N and unloaded at 0.7 m/s^2).
-->
<robot name="mm_pin_mobile_manipulator">
  <material name="grey"><color rgba="0.55 0.57 0.60 1.0"/></material>
  <material name="black"><color rgba="0.10 0.10 0.10 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.50 0.10 1.0"/></material>
  <material name="blue"><color rgba="0.20 0.40 0.85 1.0"/></material>
  <material name="red"><color rgba="0.85 0.15 0.15 1.0"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="39.5"/>
      <inertia ixx="6.0" ixy="0" ixz="0" iyy="6.0" iyz="0" izz="11.46343"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.8 0.7 0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.8 0.7 0.2"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.3 0 0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.02"/></geometry>
      <material name="black"/>
    </visual>
  </link>

  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left"/>
    <origin xyz="0 0.4 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="62.5" velocity="10.0"/>
  </joint>
  <link name="wheel_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.11" length="0.05"/></geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="0.06 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.01 0.02"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.11" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right"/>
    <origin xyz="0 -0.4 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="62.5" velocity="10.0"/>
  </joint>
  <link name="wheel_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.11" length="0.05"/></geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="0.06 -0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.01 0.02"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.11" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front"/>
    <origin xyz="0.35 0 -0.07" rpy="0 0 0"/>
  </joint>
  <link name="caster_front">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.00016" ixy="0" ixz="0" iyy="0.00016" iyz="0" izz="0.00016"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>

  <joint name="caster_rear_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_rear"/>
    <origin xyz="-0.35 0 -0.07" rpy="0 0 0"/>
  </joint>
  <link name="caster_rear">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.00016" ixy="0" ixz="0" iyy="0.00016" iyz="0" izz="0.00016"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0.3 0 0.17" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="62.5" velocity="3.0"/>
  </joint>
  <link name="arm_link_1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00010416666666666667" ixy="0" ixz="0" iyy="0.0067041666666666664" iyz="0" izz="0.006733333333333333"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.04 0.03"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.04 0.03"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0.4 0 0.035" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="62.5" velocity="3.0"/>
  </joint>
  <link name="arm_link_2">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.00004447916666666667" ixy="0" ixz="0" iyy="0.0035911458333333336" iyz="0" izz="0.0035991666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.03 0.025"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.03 0.025"/></geometry>
    </collision>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="arm_link_2"/>
    <child link="tip"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.000036" ixy="0" ixz="0" iyy="0.000036" iyz="0" izz="0.000036"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="red"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
</robot>

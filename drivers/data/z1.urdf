<?xml version="1.0"?>
<!--
  Unitree Z1 arm (with the Unitree gripper), written for geff-mm from /work/shared/HARDWARE.md
  ("Z1 kinematics", taken from the public z1 URDF). This file is the one source of the Z1
  kinematic and limit numbers for drivers (drivers/z1_model.py), motion (pinocchio) and sim (MuJoCo).

  - Joint origins, axes, limits, efforts, masses and centres of mass: as in HARDWARE.md.
    Velocity limit 3.1415 rad/s on every joint.
  - Inertias are NOT the vendor values: each is a solid box or solid cylinder approximation
    of the link shape (about the link COM, axes aligned with the link frame).
  - Collision and visual shapes are simple primitives (boxes, cylinders) sized to enclose the
    real link roughly; no meshes, so any loader works without mesh files.
  - gripper_tcp (fixed, child of gripperStator at x = 0.1 m, i.e. 0.151 m beyond link06):
    the tool centre point between the jaws, x axis pointing out of the gripper (approach
    direction), z axis towards the moving jaw. Motion plans grasps for this frame.
  - jointGripper: negative = open (range -pi/2 .. 0); the moving jaw rotates about y.
-->
<robot name="z1">
  <!-- MuJoCo reads this; pinocchio/urdfdom ignore it. Keeps fixed frames and visuals. -->
  <mujoco>
    <compiler fusestatic="false" discardvisual="false" balanceinertia="true"/>
  </mujoco>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="light"><color rgba="0.8 0.8 0.82 1"/></material>
  <link name="world"/>
  <joint name="base" type="fixed">
    <parent link="world"/><child link="link00"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="link00">
    <inertial>
      <!-- inertia: solid cylinder r=0.045 m, l=0.0585 m along z approximation -->
      <origin xyz="-0.00335 -0.00014 0.02496" rpy="0 0 0"/>
      <mass value="0.4725"/>
      <inertia ixx="0.000373954" ixy="0" ixz="0" iyy="0.000373954" iyz="0" izz="0.000478406"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0585"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0585"/></geometry>
    </collision>
  </link>
  <link name="link01">
    <inertial>
      <!-- inertia: solid cylinder r=0.04 m, l=0.045 m along z approximation -->
      <origin xyz="0 -0.00025 0.02317" rpy="0 0 0"/>
      <mass value="0.6733"/>
      <inertia ixx="0.000382939" ixy="0" ixz="0" iyy="0.000382939" iyz="0" izz="0.00053864"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.045"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.045" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link00"/><child link="link01"/>
    <origin xyz="0 0 0.0585" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6179938779914944" upper="2.6179938779914944" effort="30" velocity="3.1415"/>
  </joint>
  <link name="link02">
    <inertial>
      <!-- inertia: solid cylinder r=0.03 m, l=0.35 m along x approximation -->
      <origin xyz="-0.11013 0.0024 0.00158" rpy="0 0 0"/>
      <mass value="1.1913"/>
      <inertia ixx="0.000536085" ixy="0" ixz="0" iyy="0.0124292" iyz="0" izz="0.0124292"/>
    </inertial>
    <visual>
      <origin xyz="-0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.027" length="0.29"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="-0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.027" length="0.29"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link01"/><child link="link02"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.9670597283903604" effort="60" velocity="3.1415"/>
  </joint>
  <link name="link03">
    <inertial>
      <!-- inertia: solid box 0.218 0.05 0.06 m approximation -->
      <origin xyz="0.10609 -0.00542 0.03476" rpy="0 0 0"/>
      <mass value="0.8394"/>
      <inertia ixx="0.000426695" ixy="0" ixz="0" iyy="0.00357612" iyz="0" izz="0.00349918"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.12 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.15 0.045 0.045"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0.12 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.15 0.045 0.045"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link02"/><child link="link03"/>
    <origin xyz="-0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8797932657906435" upper="0" effort="30" velocity="3.1415"/>
  </joint>
  <link name="link04">
    <inertial>
      <!-- inertia: solid cylinder r=0.03 m, l=0.07 m along x approximation -->
      <origin xyz="0.04367 0.00365 -0.0017" rpy="0 0 0"/>
      <mass value="0.564"/>
      <inertia ixx="0.0002538" ixy="0" ixz="0" iyy="0.0003572" iyz="0" izz="0.0003572"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.028" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.03 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.028" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link03"/><child link="link04"/>
    <origin xyz="0.218 0 0.057" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5184364492350666" upper="1.5184364492350666" effort="30" velocity="3.1415"/>
  </joint>
  <link name="link05">
    <inertial>
      <!-- inertia: solid cylinder r=0.03 m, l=0.05 m along x approximation -->
      <origin xyz="0.03122 0 0.00646" rpy="0 0 0"/>
      <mass value="0.3894"/>
      <inertia ixx="0.00017523" ixy="0" ixz="0" iyy="0.00016874" iyz="0" izz="0.00016874"/>
    </inertial>
    <visual>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link04"/><child link="link05"/>
    <origin xyz="0.07 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.3439035240356338" upper="1.3439035240356338" effort="30" velocity="3.1415"/>
  </joint>
  <link name="link06">
    <inertial>
      <!-- inertia: solid cylinder r=0.03 m, l=0.05 m along x approximation -->
      <origin xyz="0.02416 -0.00017 -0.00144" rpy="0 0 0"/>
      <mass value="0.2888"/>
      <inertia ixx="0.00012996" ixy="0" ixz="0" iyy="0.000125147" iyz="0" izz="0.000125147"/>
    </inertial>
    <visual>
      <origin xyz="0.025 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.024" length="0.04"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.025 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.024" length="0.04"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link05"/><child link="link06"/>
    <origin xyz="0.0492 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="30" velocity="3.1415"/>
  </joint>
  <link name="gripperStator">
    <inertial>
      <!-- inertia: solid box 0.13 0.06 0.05 m approximation -->
      <origin xyz="0.04764 -0.00036 -0.00249" rpy="0 0 0"/>
      <mass value="0.526"/>
      <inertia ixx="0.000267383" ixy="0" ixz="0" iyy="0.000850367" iyz="0" izz="0.000898583"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.07 0.06"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.07 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.09 0 -0.012" rpy="0 0 0"/>
      <geometry><box size="0.08 0.035 0.012"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0.09 0 -0.012" rpy="0 0 0"/>
      <geometry><box size="0.08 0.035 0.012"/></geometry>
    </collision>
  </link>
  <joint name="gripperStator" type="fixed">
    <parent link="link06"/><child link="gripperStator"/>
    <origin xyz="0.051 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripperMover">
    <inertial>
      <!-- inertia: solid box 0.08 0.035 0.02 m approximation -->
      <origin xyz="0.01321 0.00477 0.00381" rpy="0 0 0"/>
      <mass value="0.2762"/>
      <inertia ixx="3.74021e-05" ixy="0" ixz="0" iyy="0.000156513" iyz="0" izz="0.000175502"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 0.012" rpy="0 0 0"/>
      <geometry><box size="0.08 0.035 0.012"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 0.012" rpy="0 0 0"/>
      <geometry><box size="0.08 0.035 0.012"/></geometry>
    </collision>
  </link>
  <joint name="jointGripper" type="revolute">
    <parent link="gripperStator"/><child link="gripperMover"/>
    <origin xyz="0.049 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="0" effort="30" velocity="3.1415"/>
  </joint>
  <!-- Tool centre point between the jaws, 0.1 m beyond the gripper origin (gripperStator). -->
  <link name="gripper_tcp"/>
  <joint name="gripper_tcp_joint" type="fixed">
    <parent link="gripperStator"/><child link="gripper_tcp"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
</robot>

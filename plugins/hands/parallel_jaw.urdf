<?xml version="1.0"?>
<!--
  Franka Emika Panda hand as a floating two-finger gripper, built from boxes with the
  real hand's dimensions (Franka datasheet and pybullet_data/franka_panda/panda.urdf):
  fingers 0.054 m long, each travelling 0 to 0.04 m, so the jaws open to 0.08 m; hand
  body 0.204 m across the fingers' travel, 0.063 m thick, 0.0584 m from flange to the
  finger base.

  Frame of the base link ("hand frame"): origin at the centre of the palm face, where
  the fingers are mounted; +z is the approach direction (out of the palm, along the
  fingers); the fingers close along +-y (left finger on +y). The fingertip centre, the
  point a grasp centres on (Franka's TCP, 0.1034 m from the flange), is 0.045 m along +z.
  Finger joint positions are the distance of each finger's inner face from the centre
  plane y = 0, so the opening is the sum of the two.
  The constants are repeated in parallel_jaw.py (ParallelJawHand); tests compare them.
-->
<robot name="parallel_jaw">
  <material name="hand_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="finger_grey"><color rgba="0.25 0.25 0.25 1"/></material>

  <link name="hand">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="0.73"/>
      <inertia ixx="0.0027" ixy="0" ixz="0" iyy="0.00046" iyz="0" izz="0.0028"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0292" rpy="0 0 0"/>
      <geometry><box size="0.063 0.204 0.0584"/></geometry>
      <material name="hand_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0292" rpy="0 0 0"/>
      <geometry><box size="0.063 0.204 0.0584"/></geometry>
    </collision>
  </link>

  <link name="left_finger">
    <contact>
      <lateral_friction value="1.0"/>
      <spinning_friction value="0.002"/>
    </contact>
    <inertial>
      <origin xyz="0 0.007 0.027" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.3e-5" ixy="0" ixz="0" iyy="1.4e-5" iyz="0" izz="2.7e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0.007 0.027" rpy="0 0 0"/>
      <geometry><box size="0.021 0.014 0.054"/></geometry>
      <material name="finger_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.007 0.027" rpy="0 0 0"/>
      <geometry><box size="0.021 0.014 0.054"/></geometry>
    </collision>
  </link>

  <link name="right_finger">
    <contact>
      <lateral_friction value="1.0"/>
      <spinning_friction value="0.002"/>
    </contact>
    <inertial>
      <origin xyz="0 -0.007 0.027" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.3e-5" ixy="0" ixz="0" iyy="1.4e-5" iyz="0" izz="2.7e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.007 0.027" rpy="0 0 0"/>
      <geometry><box size="0.021 0.014 0.054"/></geometry>
      <material name="finger_grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.007 0.027" rpy="0 0 0"/>
      <geometry><box size="0.021 0.014 0.054"/></geometry>
    </collision>
  </link>

  <joint name="finger_joint1" type="prismatic">
    <parent link="hand"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="140" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>

  <joint name="finger_joint2" type="prismatic">
    <parent link="hand"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="140" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>
</robot>

<?xml version="1.0"?>
<robot name="tallbottle">
  <link name="base">
    <inertial>
      <origin xyz="0 -8.67361738e-19 0.138142249" rpy="0 0 0" />
      <mass value="0.6" />
      <inertia ixx="0.00439306859" ixy="1.16795297e-20" ixz="8.17567079e-20" iyy="0.00439306859" iyz="4.67181188e-20" izz="0.0004477288" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="tallbottle_color">
        <color rgba="0.1 0.5 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="convex.obj" scale="1 1 1" />
      </geometry>
    </collision>
  </link>
</robot>

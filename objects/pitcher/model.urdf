<?xml version="1.0"?>
<robot name="pitcher">
  <link name="base">
    <inertial>
      <origin xyz="5.20417043e-18 0 0.114770014" rpy="0 0 0" />
      <mass value="0.6" />
      <inertia ixx="0.00468281251" ixy="-0" ixz="0.00023842333" iyy="0.007346661" iyz="-0" izz="0.00496493377" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="pitcher_color">
        <color rgba="0.6 0.85 0.95 1" />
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

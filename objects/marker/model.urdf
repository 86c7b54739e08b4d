<?xml version="1.0"?>
<robot name="marker">
  <link name="base">
    <inertial>
      <origin xyz="6.07153217e-18 2.71050543e-20 0.0105" rpy="0 0 0" />
      <mass value="0.015" />
      <inertia ixx="7.35211013e-07" ixy="1.03943766e-22" ixz="-1.44920093e-14" iyy="1.87546949e-05" iyz="7.19992646e-24" izz="1.87546949e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="marker_color">
        <color rgba="0.95 0.95 0.15 1" />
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

<?xml version="1.0"?>
<robot name="box">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.0375" rpy="0 0 0" />
      <mass value="0.07" />
      <inertia ixx="6.13958333e-05" ixy="-0" ixz="-0" iyy="0.000139125" iyz="-0" izz="0.000134895833" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="box_color">
        <color rgba="0.6 0.2 0.25 1" />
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

<?xml version="1.0"?>
<robot name="can">
  <link name="base">
    <inertial>
      <origin xyz="-5.51455067e-19 8.0211646e-19 0.05" rpy="0 0 0" />
      <mass value="0.35" />
      <inertia ixx="0.000389705927" ixy="-1.50788495e-22" ixz="-1.31597232e-21" iyy="0.000389705927" iyz="2.25186786e-37" izz="0.00019607852" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="can_color">
        <color rgba="0.8 0.8 0.85 1" />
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

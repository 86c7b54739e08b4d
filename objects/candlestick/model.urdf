<?xml version="1.0"?>
<robot name="candlestick">
  <link name="base">
    <inertial>
      <origin xyz="1.30104261e-18 4.33680869e-19 0.0768635406" rpy="0 0 0" />
      <mass value="0.4" />
      <inertia ixx="0.00278009025" ixy="1.46971097e-15" ixz="-6.4906958e-20" iyy="0.00278009063" iyz="-1.94720874e-20" izz="0.000324914464" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="candlestick_color">
        <color rgba="0.85 0.7 0.1 1" />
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

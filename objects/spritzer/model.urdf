<?xml version="1.0"?>
<robot name="spritzer">
  <link name="base">
    <inertial>
      <origin xyz="-3.46944695e-18 -7.58941521e-19 0.112634654" rpy="0 0 0" />
      <mass value="0.45" />
      <inertia ixx="0.00266204724" ixy="-9.3081566e-17" ixz="-0.000186579114" iyy="0.0027367342" iyz="8.95165686e-21" izz="0.000464284565" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="spritzer_color">
        <color rgba="0.1 0.27 0.9 1" />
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

<?xml version="1.0"?>
<robot name="bowl">
  <link name="base">
    <inertial>
      <origin xyz="-1.30104261e-18 6.50521303e-18 0.0299742779" rpy="0 0 0" />
      <mass value="0.3" />
      <inertia ixx="0.000667047601" ixy="-4.24278302e-14" ixz="9.62425994e-21" iyy="0.000667125157" iyz="-9.62425994e-21" izz="0.00113735212" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="bowl_color">
        <color rgba="0.95 0.85 0.55 1" />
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

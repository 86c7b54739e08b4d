<?xml version="1.0"?>
<robot name="cooler">
  <link name="base">
    <inertial>
      <origin xyz="0 -7.41650459e-19 0.115293685" rpy="0 0 0" />
      <mass value="1.2" />
      <inertia ixx="0.00904089493" ixy="-0" ixz="-0" iyy="0.0133276117" iyz="8.05104213e-20" izz="0.0115220371" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="cooler_color">
        <color rgba="0.2 0.25 0.55 1" />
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

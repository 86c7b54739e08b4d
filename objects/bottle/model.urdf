<?xml version="1.0"?>
<robot name="bottle">
  <link name="base">
    <inertial>
      <origin xyz="-1.30104261e-18 0 0.0900414559" rpy="0 0 0" />
      <mass value="0.52" />
      <inertia ixx="0.00166669612" ixy="8.10494454e-21" ixz="2.94725256e-20" iyy="0.00166669612" iyz="1.17890102e-20" izz="0.000253171617" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="bottle_color">
        <color rgba="0.3 0.75 0.85 1" />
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

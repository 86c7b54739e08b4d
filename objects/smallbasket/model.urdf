<?xml version="1.0"?>
<robot name="smallbasket">
  <link name="base">
    <inertial>
      <origin xyz="-1.38777878e-17 -6.52023056e-18 0.0380558026" rpy="0 0 0" />
      <mass value="0.25" />
      <inertia ixx="0.000976319757" ixy="-2.12885644e-16" ixz="3.49298066e-19" iyy="0.00146520252" iyz="4.21334103e-20" izz="0.00181417334" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="smallbasket_color">
        <color rgba="0.1 0.72 0.72 1" />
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

<?xml version="1.0"?>
<robot name="bigbasket">
  <link name="base">
    <inertial>
      <origin xyz="6.33174069e-17 4.85722573e-17 0.0841788215" rpy="0 0 0" />
      <mass value="0.45" />
      <inertia ixx="0.00364128101" ixy="-2.28647663e-15" ixz="-1.35059862e-18" iyy="0.00545556925" iyz="-0" izz="0.00469742546" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="bigbasket_color">
        <color rgba="0.65 0.15 0.75 1" />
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

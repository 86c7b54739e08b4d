<?xml version="1.0"?>
<robot name="cup">
  <link name="base">
    <inertial>
      <origin xyz="-8.67361738e-19 -1.08420217e-18 0.0490692473" rpy="0 0 0" />
      <mass value="0.02" />
      <inertia ixx="2.96912037e-05" ixy="4.36999361e-22" ixz="9.64412383e-22" iyy="2.96912037e-05" iyz="5.53783673e-22" izz="2.16180076e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="cup_color">
        <color rgba="0.95 0.95 0.9 1" />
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

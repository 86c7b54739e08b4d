<?xml version="1.0"?>
<robot name="mug">
  <link name="base">
    <inertial>
      <origin xyz="6.9388939e-18 -8.67361738e-18 0.0420461498" rpy="0 0 0" />
      <mass value="0.35" />
      <inertia ixx="0.000507600991" ixy="7.73663871e-15" ixz="-1.89600677e-05" iyy="0.000664675667" iyz="-1.12390164e-14" izz="0.00056376389" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="mug_color">
        <color rgba="0.35 0.25 0.2 1" />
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

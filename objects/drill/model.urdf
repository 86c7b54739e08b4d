<?xml version="1.0"?>
<robot name="drill">
  <link name="base">
    <inertial>
      <origin xyz="0 -1.73472348e-18 0.114955898" rpy="0 0 0" />
      <mass value="1.3" />
      <inertia ixx="0.00861419056" ixy="3.66344117e-13" ixz="-0.00174347157" iyy="0.0109958072" iyz="1.46119279e-13" izz="0.00332171296" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="drill_color">
        <color rgba="0.95 0.55 0.05 1" />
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

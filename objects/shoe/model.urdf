<?xml version="1.0"?>
<robot name="shoe">
  <link name="base">
    <inertial>
      <origin xyz="0 9.30086268e-19 0.0617620555" rpy="0 0 0" />
      <mass value="0.4" />
      <inertia ixx="0.00099155647" ixy="-1.01028738e-14" ixz="0.000287176589" iyy="0.00231773954" iyz="4.94761622e-15" izz="0.00191318987" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="shoe_color">
        <color rgba="0.8 0.1 0.1 1" />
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

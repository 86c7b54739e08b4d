<?xml version="1.0"?>
<robot name="teacup">
  <link name="base">
    <inertial>
      <origin xyz="3.46944695e-18 6.9388939e-18 0.0455820392" rpy="0 0 0" />
      <mass value="0.4" />
      <inertia ixx="0.0008161513" ixy="-6.09700646e-15" ixz="-7.27413177e-06" iyy="0.000925578052" iyz="6.74129209e-15" izz="0.00104341289" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <mesh filename="collision.obj" scale="1 1 1" />
      </geometry>
      <material name="teacup_color">
        <color rgba="0.4 0.6 0.9 1" />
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

<?xml version="1.0"?>
<!-- Macros of the PA-10 test description (tests/test_xacro.py): one link = a solid cylinder. -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="cyl_link" params="name mass r h cz">
    <link name="${name}">
      <inertial>
        <origin xyz="0 0 ${cz}" rpy="0 0 0"/>
        <mass value="${mass}"/>
        <inertia ixx="${mass*(3*r*r+h*h)/12}" ixy="0" ixz="0" iyy="${mass*(3*r*r+h*h)/12}" iyz="0" izz="${0.5*mass*r*r}"/>
      </inertial>
      <visual><origin xyz="0 0 ${cz}" rpy="0 0 0"/><geometry><cylinder radius="${r}" length="${h}"/></geometry></visual>
      <collision><origin xyz="0 0 ${cz}" rpy="0 0 0"/><geometry><cylinder radius="${r}" length="${h}"/></geometry></collision>
    </link>
  </xacro:macro>
  <xacro:macro name="rev_joint" params="name parent child z axis lim_deg vel effort">
    <joint name="${name}" type="revolute">
      <parent link="${parent}"/><child link="${child}"/>
      <origin xyz="0 0 ${z}" rpy="0 0 0"/><axis xyz="${axis}"/>
      <limit lower="${-lim_deg*pi/180}" upper="${lim_deg*pi/180}" velocity="${vel}" effort="${effort}"/>
    </joint>
  </xacro:macro>
</robot>

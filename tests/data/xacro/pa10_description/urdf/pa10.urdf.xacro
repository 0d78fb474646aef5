<?xml version="1.0"?>
<!-- A xacro description of the PA-10 (same kinematics as cells/robots/pa10.urdf), written for
     tests/test_xacro.py: properties, macros from an included file found with $(find), args. -->
<robot name="pa10" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="flange_length" default="0.070"/>
  <xacro:arg name="tool_mesh" default="false"/>
  <xacro:include filename="$(find pa10_description)/urdf/pa10_macros.xacro"/>
  <xacro:property name="upper_arm" value="0.450"/>
  <xacro:property name="forearm" value="0.480"/>
  <xacro:property name="wrist_speed" value="${2*pi}"/>

  <xacro:cyl_link name="base_link" mass="8.0" r="0.10" h="0.08" cz="0.04"/>
  <xacro:cyl_link name="S1_link" mass="9.0" r="0.085" h="0.26" cz="0.17"/>
  <xacro:rev_joint name="S1" parent="base_link" child="S1_link" z="0.0" axis="0 0 1" lim_deg="177" vel="1.0" effort="232"/>
  <xacro:cyl_link name="S2_link" mass="6.5" r="0.075" h="0.30" cz="0.15"/>
  <xacro:rev_joint name="S2" parent="S1_link" child="S2_link" z="0.317" axis="1 0 0" lim_deg="94" vel="1.0" effort="232"/>
  <xacro:cyl_link name="S3_link" mass="4.5" r="0.070" h="0.16" cz="0.37"/>
  <xacro:rev_joint name="S3" parent="S2_link" child="S3_link" z="0.0" axis="0 0 1" lim_deg="174" vel="2.0" effort="100"/>
  <xacro:cyl_link name="E1_link" mass="3.5" r="0.062" h="0.26" cz="0.13"/>
  <xacro:rev_joint name="E1" parent="S3_link" child="E1_link" z="${upper_arm}" axis="1 0 0" lim_deg="137" vel="2.0" effort="100"/>
  <xacro:cyl_link name="E2_link" mass="2.5" r="0.058" h="0.12" cz="0.36"/>
  <xacro:rev_joint name="E2" parent="E1_link" child="E2_link" z="0.0" axis="0 0 1" lim_deg="255" vel="${wrist_speed}" effort="14.5"/>
  <xacro:cyl_link name="W1_link" mass="1.2" r="0.050" h="0.06" cz="0.03"/>
  <xacro:rev_joint name="W1" parent="E2_link" child="W1_link" z="${forearm}" axis="1 0 0" lim_deg="165" vel="${wrist_speed}" effort="14.5"/>
  <xacro:cyl_link name="W2_link" mass="0.4" r="0.045" h="0.04" cz="0.05"/>
  <xacro:rev_joint name="W2" parent="W1_link" child="W2_link" z="0.0" axis="0 0 1" lim_deg="255" vel="${wrist_speed}" effort="14.5"/>

  <link name="flange">
    <xacro:if value="$(arg tool_mesh)">
      <collision>
        <origin xyz="0 0 0.02" rpy="0 0 0"/>
        <geometry><mesh filename="package://pa10_description/meshes/flange_plate.stl" scale="0.001 0.001 0.001"/></geometry>
      </collision>
    </xacro:if>
  </link>
  <joint name="flange_fixed" type="fixed">
    <parent link="W2_link"/><child link="flange"/>
    <origin xyz="0 0 $(arg flange_length)" rpy="0 0 0"/>
  </joint>
</robot>

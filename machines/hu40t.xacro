<?xml version="1.0"?>
<!--
  HU40T-class horizontal five-axis machining centre, topology WCBXFZYSt (Givi 2015, chapter 3).

  Branches from the foundation F:   foundation -> X -> B -> C -> workpiece
                                    foundation -> Z -> Y -> spindle -> tool
  Frames and signs (machtool SPEC section 2):
  - F (link "foundation") is at the intersection of the B and C axes, axes parallel to X, Y, Z.
  - A positive X command moves the tool +X relative to the workpiece: the X table moves -X.
  - Y and Z carry the spindle: the tool tip moves +Y, +Z.
  - Rotary directions are ISO 841 for table axes: a positive B or C command turns the tool
    positively relative to the workpiece, so the table turns the workpiece the negative way,
    by R_y(-b) then R_z(-c) about F (the B and C joint axes are -y and -z). The tool axis in the
    workpiece frame is R_z(c) R_y(b) z = (sin b cos c, sin b sin c, cos b), as CAM
    post-processors for B/C table machines assume. Evidence (Givi 2015): the cone-frustum
    program of Fig. 5-8, cut on this machine and measured as a cone, is a 30-degree cone with
    these directions and no cone with the opposite ones; they also give the sign of the Z
    corrections of the compensated programs the thesis machined (Table 3-3, Fig. 5-9a).
  - The X, B and C joint frames and the workpiece frame W (= C frame) are at F with the axes at 0.
  - The Z joint, Y joint and spindle frames are at the spindle gauge point, at (0, 0, L) with the
    axes at 0, L the tool length; the tool-tip frame is the spindle frame translated by (0, 0, -L),
    its z axis along +Z (from the tip into the spindle).
  So the G-code axes of a workpiece point w reached with indexation (b, c) are
  (x, y, z) = R_y(-b) R_z(-c) w, and G-code Z is the tool tip (as with G43 active).
  Link errors keep their ISO 230-1 meaning whatever the directions: EX0C is the offset in X of
  the C axis line from the B axis line, EA0C and EB0C its tilts about X and Y, and so on.

  Lengths in metres, angles in radians (URDF). The tool length is a xacro argument in mm.
-->
<robot name="hu40t" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="tool_length" default="157.3"/>
  <xacro:property name="L" value="${float($(arg tool_length)) / 1000.0}"/>
  <xacro:property name="turns" value="${100 * 2 * pi}"/>

  <!-- What machtool reads: the frames by name and the machine's minimal link-error set (Eq. 4-3). -->
  <machtool workpiece_frame="workpiece" tool_frame="tool" default_errors="hu40t/errors-first.yaml" default_program="hu40t/slot.nc" topology="WCBXFZYSt">
    <minimal_link_errors>EA0B EC0B EX0C EA0C EB0C EB0Z EA0Y EC0Y</minimal_link_errors>
  </machtool>

  <material name="cast"><color rgba="0.55 0.58 0.62 1"/></material>
  <material name="carriage"><color rgba="0.25 0.45 0.70 1"/></material>
  <material name="table"><color rgba="0.80 0.55 0.20 1"/></material>
  <material name="head"><color rgba="0.35 0.60 0.35 1"/></material>
  <material name="tool"><color rgba="0.85 0.85 0.90 1"/></material>

  <link name="foundation">
    <visual>
      <origin xyz="0 -0.55 0" rpy="0 0 0"/>
      <geometry><box size="1.4 0.2 1.6"/></geometry>
      <material name="cast"/>
    </visual>
  </link>

  <!-- Workpiece branch -->
  <joint name="X" type="prismatic">
    <parent link="foundation"/>
    <child link="x_carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.35" upper="0.35" effort="10000" velocity="0.8"/>
  </joint>
  <link name="x_carriage">
    <visual>
      <origin xyz="0 -0.40 0" rpy="0 0 0"/>
      <geometry><box size="0.6 0.1 0.6"/></geometry>
      <material name="carriage"/>
    </visual>
  </link>

  <joint name="B" type="revolute">
    <parent link="x_carriage"/>
    <child link="b_cradle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="${-radians(120)}" upper="${radians(120)}" effort="10000" velocity="1.0"/>
  </joint>
  <link name="b_cradle">
    <visual>
      <origin xyz="0 -0.30 0" rpy="${pi/2} 0 0"/>
      <geometry><cylinder radius="0.25" length="0.08"/></geometry>
      <material name="carriage"/>
    </visual>
  </link>

  <joint name="C" type="revolute">
    <parent link="b_cradle"/>
    <child link="c_table"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="${-turns}" upper="${turns}" effort="10000" velocity="2.0"/>
  </joint>
  <link name="c_table">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.06"/></geometry>
      <material name="table"/>
    </visual>
  </link>

  <joint name="workpiece_mount" type="fixed">
    <parent link="c_table"/>
    <child link="workpiece"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="workpiece">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.12 0.08 0.1"/></geometry>
      <material name="table"/>
    </visual>
  </link>

  <!-- Tool branch -->
  <joint name="Z" type="prismatic">
    <parent link="foundation"/>
    <child link="z_column"/>
    <origin xyz="0 0 ${L}" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.15" upper="0.60" effort="10000" velocity="0.8"/>
  </joint>
  <link name="z_column">
    <visual>
      <origin xyz="0 0 0.45" rpy="0 0 0"/>
      <geometry><box size="0.5 0.5 0.3"/></geometry>
      <material name="cast"/>
    </visual>
  </link>

  <joint name="Y" type="prismatic">
    <parent link="z_column"/>
    <child link="y_head"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.35" upper="0.35" effort="10000" velocity="0.8"/>
  </joint>
  <link name="y_head">
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.3"/></geometry>
      <material name="head"/>
    </visual>
  </link>

  <joint name="spindle_mount" type="fixed">
    <parent link="y_head"/>
    <child link="spindle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="spindle">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
      <material name="head"/>
    </visual>
  </link>

  <joint name="tool_mount" type="fixed">
    <parent link="spindle"/>
    <child link="tool"/>
    <origin xyz="0 0 ${-L}" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <visual>
      <origin xyz="0 0 ${L / 2}" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0095" length="${L}"/></geometry>
      <material name="tool"/>
    </visual>
  </link>
</robot>

<?xml version="1.0"?>
<!-- KUKA LBR iiwa 7 R800 kinematics as lbr-stack (lbr_fri_ros2_stack, lbr_description/iiwa7)
     describes it: joints lbr_A1…lbr_A7, flange lbr_link_ee 0.035 m past link 7, limits from
     the KUKA data sheet (position ±170/120/170/120/170/120/175°, velocity
     98/98/100/130/140/180/180 °/s). Plus the ultrasound probe: a fixed joint lbr_link_ee →
     probe whose origin is the probe calibration (flange → transducer-face centre; probe +z =
     beam, +y = array). Default: a convex probe on a flange adapter, face 0.125 m along the
     flange axis, array along flange y. Kinematics only (no meshes or inertias). -->
<robot name="iiwa7_probe">
  <link name="lbr_link_0"/>
  <link name="lbr_link_1"/>
  <link name="lbr_link_2"/>
  <link name="lbr_link_3"/>
  <link name="lbr_link_4"/>
  <link name="lbr_link_5"/>
  <link name="lbr_link_6"/>
  <link name="lbr_link_7"/>
  <link name="lbr_link_ee"/>
  <link name="probe"/>

  <joint name="lbr_A1" type="revolute">
    <parent link="lbr_link_0"/>
    <child link="lbr_link_1"/>
    <origin xyz="0 0 0.1475" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="1.71042" effort="200"/>
  </joint>
  <joint name="lbr_A2" type="revolute">
    <parent link="lbr_link_1"/>
    <child link="lbr_link_2"/>
    <origin xyz="0 -0.0105 0.193" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="1.71042" effort="200"/>
  </joint>
  <joint name="lbr_A3" type="revolute">
    <parent link="lbr_link_2"/>
    <child link="lbr_link_3"/>
    <origin xyz="0 0.0105 0.1745" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="1.74533" effort="200"/>
  </joint>
  <joint name="lbr_A4" type="revolute">
    <parent link="lbr_link_3"/>
    <child link="lbr_link_4"/>
    <origin xyz="0 0.0105 0.2255" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="2.26893" effort="200"/>
  </joint>
  <joint name="lbr_A5" type="revolute">
    <parent link="lbr_link_4"/>
    <child link="lbr_link_5"/>
    <origin xyz="0 -0.0105 0.1745" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="2.44346" effort="200"/>
  </joint>
  <joint name="lbr_A6" type="revolute">
    <parent link="lbr_link_5"/>
    <child link="lbr_link_6"/>
    <origin xyz="0 -0.0707 0.2255" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="3.14159" effort="200"/>
  </joint>
  <joint name="lbr_A7" type="revolute">
    <parent link="lbr_link_6"/>
    <child link="lbr_link_7"/>
    <origin xyz="0 0.0705 0.0909" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05433" upper="3.05433" velocity="3.14159" effort="200"/>
  </joint>
  <joint name="lbr_joint_ee" type="fixed">
    <parent link="lbr_link_7"/>
    <child link="lbr_link_ee"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>
  <joint name="probe_calibration" type="fixed">
    <parent link="lbr_link_ee"/>
    <child link="probe"/>
    <origin xyz="0 0 0.125" rpy="0 0 0"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!-- Copyright 2026 curved_deposition contributors
     SPDX-License-Identifier: Apache-2.0

  Hexapod (Stewart-Gough, 6-UPS) deposition platform, hung NOZZLE-ON-PLATFORM: the base plate is
  bolted to an overhead frame (base_link z up, plate at z = 0), the moving platform hangs below it
  and carries the nozzle pointing down at a fixed print bed. The part frame is placed in base_link
  like for the serial arms (config/hexapod.yaml).

  Geometry (metres, degrees): base anchors on a circle of radius 0.30 at 120k +/- 7.5 deg, z = 0;
  platform anchors on a circle of radius 0.10 at 120k + 60 +/- 7.5 deg in the platform frame; leg i
  joins base anchor i to the nearest platform anchor (zig-zag). Home: platform 0.50 below the base,
  level, every leg 0.5546 long. Nozzle tip 0.05 below the platform centre (set in hexapod.yaml).

  Kinematic tree (Pinocchio and URDF cannot close loops):
  - platform_x/y/z (prismatic) and platform_roll/pitch/yaw (revolute, R = Rx Ry Rz) are the
    platform pose coordinates: NOT actuated, they only place the platform in the tree; the IK
    solves them for the nozzle target.
  - each leg is an open chain from its base anchor: a universal joint (legN_base_x, legN_base_y,
    +/- 30 deg), the actuated prismatic legN (value = leg length between joint centres,
    stroke 0.45 .. 0.72 m), a gimbal at the platform (legN_top_x, legN_top_y +/- 80 deg,
    legN_top_z twist +/- 90 deg). Its end link legN_end coincides with the platform frame
    platform_anchorN when the leg values are computed from the platform pose (the loop closure,
    see curved_deposition.robot.Hexapod). Anchor frames have z along the leg at home, so all
    leg angles are 0 at home.
  The wide platform-side gimbals let the nozzle tilt 60 deg (the planner's default max_tilt_deg);
  real hexapods often tilt only 20-30 deg: tighten these limits to model one.
  Collision elements (robot/collision.py): the base and platform plates and each leg's cylinder and
  rod, as drawn; the nozzle and its holder come from the planner config.
-->
<robot name="hexapod">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <link name="base_link">
    <visual><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.34" length="0.02"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.34" length="0.02"/></geometry></collision>
  </link>
  <link name="platform_x_link"/>
  <joint name="platform_x" type="prismatic">
    <parent link="base_link"/><child link="platform_x_link"/><axis xyz="1 0 0"/>
    <limit lower="-0.15" upper="0.15" effort="1000" velocity="1.0"/>
  </joint>
  <link name="platform_y_link"/>
  <joint name="platform_y" type="prismatic">
    <parent link="platform_x_link"/><child link="platform_y_link"/><axis xyz="0 1 0"/>
    <limit lower="-0.15" upper="0.15" effort="1000" velocity="1.0"/>
  </joint>
  <link name="platform_z_link"/>
  <joint name="platform_z" type="prismatic">
    <parent link="platform_y_link"/><child link="platform_z_link"/><axis xyz="0 0 1"/>
    <limit lower="-0.7" upper="-0.3" effort="1000" velocity="1.0"/>
  </joint>
  <link name="platform_roll_link"/>
  <joint name="platform_roll" type="revolute">
    <parent link="platform_z_link"/><child link="platform_roll_link"/><axis xyz="1 0 0"/>
    <limit lower="-1.30899694" upper="1.30899694" effort="1000" velocity="1.0"/>
  </joint>
  <link name="platform_pitch_link"/>
  <joint name="platform_pitch" type="revolute">
    <parent link="platform_roll_link"/><child link="platform_pitch_link"/><axis xyz="0 1 0"/>
    <limit lower="-1.30899694" upper="1.30899694" effort="1000" velocity="1.0"/>
  </joint>
  <joint name="platform_yaw" type="revolute">
    <parent link="platform_pitch_link"/><child link="platform"/><axis xyz="0 0 1"/>
    <limit lower="-1.04719755" upper="1.04719755" effort="1000" velocity="1.0"/>
  </joint>
  <link name="platform">
    <visual><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.12" length="0.02"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.12" length="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 -0.02"/><geometry><cylinder radius="0.008" length="0.04"/></geometry><material name="orange"/></visual>
  </link>
  <!-- leg 1 -->
  <link name="base_anchor1"/>
  <joint name="base_anchor1_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor1"/>
    <origin xyz="0.297433458 -0.0391578577 0" rpy="2.69416212 0 -1.40255929"/>
  </joint>
  <link name="platform_anchor1"/>
  <joint name="platform_anchor1_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor1"/>
    <origin xyz="0.0608761429 -0.079335334 0" rpy="2.69416212 0 -1.40255929"/>
  </joint>
  <link name="leg1_cardan"/>
  <joint name="leg1_base_x" type="revolute">
    <parent link="base_anchor1"/><child link="leg1_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg1_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg1_base_y" type="revolute">
    <parent link="leg1_cardan"/><child link="leg1_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg1_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg1" type="prismatic">
    <parent link="leg1_cylinder"/><child link="leg1_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg1_gimbal_a"/>
  <joint name="leg1_top_x" type="revolute">
    <parent link="leg1_rod"/><child link="leg1_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg1_gimbal_b"/>
  <joint name="leg1_top_y" type="revolute">
    <parent link="leg1_gimbal_a"/><child link="leg1_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg1_end"/>
  <joint name="leg1_top_z" type="revolute">
    <parent link="leg1_gimbal_b"/><child link="leg1_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
  <!-- leg 2 -->
  <link name="base_anchor2"/>
  <joint name="base_anchor2_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor2"/>
    <origin xyz="0.297433458 0.0391578577 0" rpy="2.69416212 0 -1.73903336"/>
  </joint>
  <link name="platform_anchor2"/>
  <joint name="platform_anchor2_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor2"/>
    <origin xyz="0.0608761429 0.079335334 0" rpy="2.69416212 0 -1.73903336"/>
  </joint>
  <link name="leg2_cardan"/>
  <joint name="leg2_base_x" type="revolute">
    <parent link="base_anchor2"/><child link="leg2_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg2_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg2_base_y" type="revolute">
    <parent link="leg2_cardan"/><child link="leg2_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg2_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg2" type="prismatic">
    <parent link="leg2_cylinder"/><child link="leg2_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg2_gimbal_a"/>
  <joint name="leg2_top_x" type="revolute">
    <parent link="leg2_rod"/><child link="leg2_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg2_gimbal_b"/>
  <joint name="leg2_top_y" type="revolute">
    <parent link="leg2_gimbal_a"/><child link="leg2_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg2_end"/>
  <joint name="leg2_top_z" type="revolute">
    <parent link="leg2_gimbal_b"/><child link="leg2_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
  <!-- leg 3 -->
  <link name="base_anchor3"/>
  <joint name="base_anchor3_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor3"/>
    <origin xyz="-0.11480503 0.27716386 0" rpy="2.69416212 0 0.691835814"/>
  </joint>
  <link name="platform_anchor3"/>
  <joint name="platform_anchor3_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor3"/>
    <origin xyz="0.0382683432 0.0923879533 0" rpy="2.69416212 0 0.691835814"/>
  </joint>
  <link name="leg3_cardan"/>
  <joint name="leg3_base_x" type="revolute">
    <parent link="base_anchor3"/><child link="leg3_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg3_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg3_base_y" type="revolute">
    <parent link="leg3_cardan"/><child link="leg3_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg3_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg3" type="prismatic">
    <parent link="leg3_cylinder"/><child link="leg3_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg3_gimbal_a"/>
  <joint name="leg3_top_x" type="revolute">
    <parent link="leg3_rod"/><child link="leg3_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg3_gimbal_b"/>
  <joint name="leg3_top_y" type="revolute">
    <parent link="leg3_gimbal_a"/><child link="leg3_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg3_end"/>
  <joint name="leg3_top_z" type="revolute">
    <parent link="leg3_gimbal_b"/><child link="leg3_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
  <!-- leg 4 -->
  <link name="base_anchor4"/>
  <joint name="base_anchor4_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor4"/>
    <origin xyz="-0.182628429 0.238006002 0" rpy="2.69416212 0 0.355361738"/>
  </joint>
  <link name="platform_anchor4"/>
  <joint name="platform_anchor4_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor4"/>
    <origin xyz="-0.0991444861 0.0130526192 0" rpy="2.69416212 0 0.355361738"/>
  </joint>
  <link name="leg4_cardan"/>
  <joint name="leg4_base_x" type="revolute">
    <parent link="base_anchor4"/><child link="leg4_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg4_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg4_base_y" type="revolute">
    <parent link="leg4_cardan"/><child link="leg4_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg4_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg4" type="prismatic">
    <parent link="leg4_cylinder"/><child link="leg4_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg4_gimbal_a"/>
  <joint name="leg4_top_x" type="revolute">
    <parent link="leg4_rod"/><child link="leg4_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg4_gimbal_b"/>
  <joint name="leg4_top_y" type="revolute">
    <parent link="leg4_gimbal_a"/><child link="leg4_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg4_end"/>
  <joint name="leg4_top_z" type="revolute">
    <parent link="leg4_gimbal_b"/><child link="leg4_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
  <!-- leg 5 -->
  <link name="base_anchor5"/>
  <joint name="base_anchor5_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor5"/>
    <origin xyz="-0.182628429 -0.238006002 0" rpy="2.69416212 -0 2.78623092"/>
  </joint>
  <link name="platform_anchor5"/>
  <joint name="platform_anchor5_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor5"/>
    <origin xyz="-0.0991444861 -0.0130526192 0" rpy="2.69416212 -0 2.78623092"/>
  </joint>
  <link name="leg5_cardan"/>
  <joint name="leg5_base_x" type="revolute">
    <parent link="base_anchor5"/><child link="leg5_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg5_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg5_base_y" type="revolute">
    <parent link="leg5_cardan"/><child link="leg5_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg5_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg5" type="prismatic">
    <parent link="leg5_cylinder"/><child link="leg5_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg5_gimbal_a"/>
  <joint name="leg5_top_x" type="revolute">
    <parent link="leg5_rod"/><child link="leg5_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg5_gimbal_b"/>
  <joint name="leg5_top_y" type="revolute">
    <parent link="leg5_gimbal_a"/><child link="leg5_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg5_end"/>
  <joint name="leg5_top_z" type="revolute">
    <parent link="leg5_gimbal_b"/><child link="leg5_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
  <!-- leg 6 -->
  <link name="base_anchor6"/>
  <joint name="base_anchor6_fixed" type="fixed">
    <parent link="base_link"/><child link="base_anchor6"/>
    <origin xyz="-0.11480503 -0.27716386 0" rpy="2.69416212 -0 2.44975684"/>
  </joint>
  <link name="platform_anchor6"/>
  <joint name="platform_anchor6_fixed" type="fixed">
    <parent link="platform"/><child link="platform_anchor6"/>
    <origin xyz="0.0382683432 -0.0923879533 0" rpy="2.69416212 -0 2.44975684"/>
  </joint>
  <link name="leg6_cardan"/>
  <joint name="leg6_base_x" type="revolute">
    <parent link="base_anchor6"/><child link="leg6_cardan"/><axis xyz="1 0 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg6_cylinder"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry></collision></link>
  <joint name="leg6_base_y" type="revolute">
    <parent link="leg6_cardan"/><child link="leg6_cylinder"/><axis xyz="0 1 0"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg6_rod"><visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="grey"/></visual><collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.012" length="0.3"/></geometry></collision></link>
  <joint name="leg6" type="prismatic">
    <parent link="leg6_cylinder"/><child link="leg6_rod"/><axis xyz="0 0 1"/>
    <limit lower="0.45" upper="0.72" effort="1000" velocity="0.2"/>
  </joint>
  <link name="leg6_gimbal_a"/>
  <joint name="leg6_top_x" type="revolute">
    <parent link="leg6_rod"/><child link="leg6_gimbal_a"/><axis xyz="1 0 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg6_gimbal_b"/>
  <joint name="leg6_top_y" type="revolute">
    <parent link="leg6_gimbal_a"/><child link="leg6_gimbal_b"/><axis xyz="0 1 0"/>
    <limit lower="-1.3962634" upper="1.3962634" effort="1000" velocity="1.0"/>
  </joint>
  <link name="leg6_end"/>
  <joint name="leg6_top_z" type="revolute">
    <parent link="leg6_gimbal_b"/><child link="leg6_end"/><axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.57079633" effort="1000" velocity="1.0"/>
  </joint>
</robot>

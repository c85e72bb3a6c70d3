<?xml version="1.0"?>
<!--
  UFactory xArm7 with the two VADER end effectors, written for VADER from the kinematic facts of
  xarm_description (joint origins, axes, limits) collected in shared/REFERENCE.md.

  Frames: every joint rotates about its own z axis. link7 is the flange (link_eef).
  Geometry: capsules sized to the real links (tube diameters 80..130 mm), cylinders and boxes for
  the tools. Visual geometry is the collision geometry, so what the console draws is what the
  planner avoids.

  Tools: a real arm carries one tool. Both VADER tools hang off link7 here; each tool is the
  subtree under a link whose name ends in `_mount` (gripper_mount, cutter_mount). vader-core keeps
  the selected tool's subtree and drops the others (see core::robot::model). Each tool subtree has
  <tool>_tcp (0.126 m along the flange z), <tool>_camera_link (the D405 body, x forward) and
  <tool>_camera_optical_frame (z forward, x right, y down).

  Camera mounts: REFERENCE gives the flange-to-camera quaternion (x, y, z, w) = (0.5, -0.5, 0.5, 0.5).
  Read as flange -> optical frame it would look along the flange's -y, sideways off the tool axis;
  read as flange -> camera body (ROS camera_link, x forward) it looks along the tool axis, which is
  what a palm camera does. We use the second reading and add the standard body -> optical rotation
  (rpy -pi/2, 0, -pi/2); the optical frame then has the flange's orientation.
-->
<robot name="xarm7_vader">
  <link name="link_base">
    <visual><origin xyz="0 0 0.09" rpy="0 0 0"/><geometry><capsule radius="0.065" length="0.05"/></geometry></visual>
    <collision><origin xyz="0 0 0.09" rpy="0 0 0"/><geometry><capsule radius="0.065" length="0.05"/></geometry></collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="link_base"/><child link="link1"/>
    <origin xyz="0 0 0.267" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="3.14"/>
  </joint>
  <link name="link1">
    <!-- column from the base up to the shoulder, and the J2 housing across it -->
    <visual><origin xyz="0 0 -0.045" rpy="0 0 0"/><geometry><capsule radius="0.06" length="0.09"/></geometry></visual>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.06" length="0.09"/></geometry></visual>
    <collision><origin xyz="0 0 -0.045" rpy="0 0 0"/><geometry><capsule radius="0.06" length="0.09"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.06" length="0.09"/></geometry></collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.059" upper="2.0944" effort="50" velocity="3.14"/>
  </joint>
  <link name="link2">
    <!-- lower half of the upper arm (the upper arm runs along -y) -->
    <visual><origin xyz="0 -0.075 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.055" length="0.15"/></geometry></visual>
    <collision><origin xyz="0 -0.075 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.055" length="0.15"/></geometry></collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 -0.293 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="30" velocity="3.14"/>
  </joint>
  <link name="link3">
    <!-- upper half of the upper arm (along -z) and the bend to the elbow (along +x) -->
    <visual><origin xyz="0 0 -0.07" rpy="0 0 0"/><geometry><capsule radius="0.05" length="0.14"/></geometry></visual>
    <visual><origin xyz="0.02625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.05" length="0.0525"/></geometry></visual>
    <collision><origin xyz="0 0 -0.07" rpy="0 0 0"/><geometry><capsule radius="0.05" length="0.14"/></geometry></collision>
    <collision><origin xyz="0.02625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.05" length="0.0525"/></geometry></collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.0525 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.19198" upper="3.927" effort="30" velocity="3.14"/>
  </joint>
  <link name="link4">
    <!-- elbow housing (along z), the offset to the forearm (along x), upper forearm (along -y) -->
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><capsule radius="0.05" length="0.09"/></geometry></visual>
    <visual><origin xyz="0.03875 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.048" length="0.0775"/></geometry></visual>
    <visual><origin xyz="0.0775 -0.085 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.045" length="0.17"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><capsule radius="0.05" length="0.09"/></geometry></collision>
    <collision><origin xyz="0.03875 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.048" length="0.0775"/></geometry></collision>
    <collision><origin xyz="0.0775 -0.085 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.045" length="0.17"/></geometry></collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0.0775 -0.3425 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="20" velocity="3.14"/>
  </joint>
  <link name="link5">
    <!-- No geometry of its own: the forearm tube is on link4 (it is symmetric about the joint 5
         axis) and stops 13 cm short of the wrist centre, the wrist housing is on link6. A longer
         tube would forbid wrist folds (joint 6 down to -97 deg) that the real arm makes. -->
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.69297" upper="3.141592653589793" effort="20" velocity="3.14"/>
  </joint>
  <link name="link6">
    <!-- wrist housing (along z) and the arm out to joint 7 (along x) -->
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><capsule radius="0.045" length="0.09"/></geometry></visual>
    <visual><origin xyz="0.038 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.042" length="0.076"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><capsule radius="0.045" length="0.09"/></geometry></collision>
    <collision><origin xyz="0.038 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.042" length="0.076"/></geometry></collision>
  </link>

  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0.076 0.097 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="20" velocity="3.14"/>
  </joint>
  <link name="link7">
    <!-- joint 7 body behind the flange -->
    <visual><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><capsule radius="0.04" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><capsule radius="0.04" length="0.06"/></geometry></collision>
  </link>

  <!-- ============ Soft three-finger gripper (gripper arm) ============ -->
  <joint name="gripper_mount_joint" type="fixed">
    <parent link="link7"/><child link="gripper_mount"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_mount">
    <!-- palm, then three soft fingers at 120 degrees on a 45 mm radius -->
    <visual><origin xyz="0 0 0.0425" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.075"/></geometry></visual>
    <visual><origin xyz="0 0.045 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></visual>
    <visual><origin xyz="-0.03897114 -0.0225 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></visual>
    <visual><origin xyz="0.03897114 -0.0225 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></visual>
    <collision><origin xyz="0 0 0.0425" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.075"/></geometry></collision>
    <collision><origin xyz="0 0.045 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></collision>
    <collision><origin xyz="-0.03897114 -0.0225 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></collision>
    <collision><origin xyz="0.03897114 -0.0225 0.1225" rpy="0 0 0"/><geometry><capsule radius="0.01" length="0.075"/></geometry></collision>
  </link>
  <joint name="gripper_tcp_joint" type="fixed">
    <parent link="gripper_mount"/><child link="gripper_tcp"/><origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <link name="gripper_tcp"/>
  <joint name="gripper_camera_joint" type="fixed">
    <parent link="gripper_mount"/><child link="gripper_camera_link"/>
    <!-- quaternion (x, y, z, w) = (0.5, -0.5, 0.5, 0.5) as rpy -->
    <origin xyz="0 0.01 0.093" rpy="0 -1.5707963267948966 1.5707963267948966"/>
  </joint>
  <link name="gripper_camera_link">
    <!-- RealSense D405 body: 42 x 42 x 23 mm, 23 mm along the viewing (x) axis, lenses on its front face at the link origin -->
    <visual><origin xyz="-0.0125 0 0" rpy="0 0 0"/><geometry><box size="0.023 0.042 0.042"/></geometry></visual>
    <collision><origin xyz="-0.0125 0 0" rpy="0 0 0"/><geometry><box size="0.023 0.042 0.042"/></geometry></collision>
  </link>
  <joint name="gripper_camera_optical_joint" type="fixed">
    <parent link="gripper_camera_link"/><child link="gripper_camera_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="gripper_camera_optical_frame"/>

  <!-- ============ Peduncle cutter (cutter arm) ============ -->
  <joint name="cutter_mount_joint" type="fixed">
    <parent link="link7"/><child link="cutter_mount"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="cutter_mount">
    <!-- motor body, then the jaws: a 50 mm wide, 12 mm thick blade pair reaching 14 mm past the TCP -->
    <visual><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.07"/></geometry></visual>
    <visual><origin xyz="0 0 0.1075" rpy="0 0 0"/><geometry><box size="0.05 0.012 0.065"/></geometry></visual>
    <collision><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.07"/></geometry></collision>
    <collision><origin xyz="0 0 0.1075" rpy="0 0 0"/><geometry><box size="0.05 0.012 0.065"/></geometry></collision>
  </link>
  <joint name="cutter_tcp_joint" type="fixed">
    <parent link="cutter_mount"/><child link="cutter_tcp"/><origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <link name="cutter_tcp"/>
  <joint name="cutter_camera_joint" type="fixed">
    <parent link="cutter_mount"/><child link="cutter_camera_link"/>
    <origin xyz="0 -0.06 0.107" rpy="0 -1.5707963267948966 1.5707963267948966"/>
  </joint>
  <link name="cutter_camera_link">
    <visual><origin xyz="-0.0125 0 0" rpy="0 0 0"/><geometry><box size="0.023 0.042 0.042"/></geometry></visual>
    <collision><origin xyz="-0.0125 0 0" rpy="0 0 0"/><geometry><box size="0.023 0.042 0.042"/></geometry></collision>
  </link>
  <joint name="cutter_camera_optical_joint" type="fixed">
    <parent link="cutter_camera_link"/><child link="cutter_camera_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="cutter_camera_optical_frame"/>
</robot>

<?xml version="1.0"?>
<!-- The skid-steer mobile manipulator (SSMM) of Aro et al., "Robust NMPC for trajectory tracking of
     skid-steer mobile manipulators with wheel-ground interactions": Table 1 (DH), Table 3 (masses,
     friction, link lengths), section 6.1 (limits).
     Base: three explicit "planar base joints" base_x, base_y (prismatic, world axes) and base_yaw
     (continuous). Wheels: massless fixed links (visual cylinders) with a contact frame under each
     wheel; their mass is part of the base mass m_b. Viscous friction b1..b5 is stored as
     <dynamics damping>: b1 on base_yaw [N m s/rad], b2 on base_x and base_y [N s/m] (isotropic in the
     plane, i.e. b2 along the heading), b3..b5 on the arm joints [N m s/rad]. -->
<robot name="ssmm">
  <material name="chassis"><color rgba="0.85 0.55 0.1 1"/></material>
  <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="arm"><color rgba="0.6 0.6 0.65 1"/></material>
  <link name="world"/>
  <link name="base_x_link"/>
  <link name="base_y_link"/>
  <joint name="base_x" type="prismatic"><parent link="world"/><child link="base_x_link"/><origin xyz="0 0 0.15"/><axis xyz="1 0 0"/><limit lower="-1000" upper="1000" effort="50" velocity="5"/><dynamics damping="0.07"/></joint>
  <joint name="base_y" type="prismatic"><parent link="base_x_link"/><child link="base_y_link"/><axis xyz="0 1 0"/><limit lower="-1000" upper="1000" effort="50" velocity="5"/><dynamics damping="0.07"/></joint>
  <joint name="base_yaw" type="continuous"><parent link="base_y_link"/><child link="base_link"/><axis xyz="0 0 1"/><limit effort="100" velocity="5"/><dynamics damping="1"/></joint>
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="12"/><inertia ixx="0.2336" iyy="0.3425" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.55 0.44 0.2"/></geometry><material name="chassis"/></visual>
  </link>
  <link name="wheel_fl_link"><visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.06"/></geometry><material name="tyre"/></visual></link>
  <joint name="wheel_fl_mount" type="fixed"><parent link="base_link"/><child link="wheel_fl_link"/><origin xyz="0.2 0.27 -0.05"/></joint>
  <link name="wheel_fl_contact"/>
  <joint name="wheel_fl_contact_joint" type="fixed"><parent link="wheel_fl_link"/><child link="wheel_fl_contact"/><origin xyz="0 0 -0.1"/></joint>
  <link name="wheel_fr_link"><visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.06"/></geometry><material name="tyre"/></visual></link>
  <joint name="wheel_fr_mount" type="fixed"><parent link="base_link"/><child link="wheel_fr_link"/><origin xyz="0.2 -0.27 -0.05"/></joint>
  <link name="wheel_fr_contact"/>
  <joint name="wheel_fr_contact_joint" type="fixed"><parent link="wheel_fr_link"/><child link="wheel_fr_contact"/><origin xyz="0 0 -0.1"/></joint>
  <link name="wheel_rl_link"><visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.06"/></geometry><material name="tyre"/></visual></link>
  <joint name="wheel_rl_mount" type="fixed"><parent link="base_link"/><child link="wheel_rl_link"/><origin xyz="-0.2 0.27 -0.05"/></joint>
  <link name="wheel_rl_contact"/>
  <joint name="wheel_rl_contact_joint" type="fixed"><parent link="wheel_rl_link"/><child link="wheel_rl_contact"/><origin xyz="0 0 -0.1"/></joint>
  <link name="wheel_rr_link"><visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.06"/></geometry><material name="tyre"/></visual></link>
  <joint name="wheel_rr_mount" type="fixed"><parent link="base_link"/><child link="wheel_rr_link"/><origin xyz="-0.2 -0.27 -0.05"/></joint>
  <link name="wheel_rr_contact"/>
  <joint name="wheel_rr_contact_joint" type="fixed"><parent link="wheel_rr_link"/><child link="wheel_rr_contact"/><origin xyz="0 0 -0.1"/></joint>
  <joint name="arm_joint_1" type="revolute"><parent link="base_link"/><child link="arm_link_1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="10"/><dynamics damping="0.12"/></joint>
  <link name="arm_link_1">
    <inertial><origin xyz="0 0 0.03"/><mass value="2.867"/><inertia ixx="0.0020069" iyy="0.0020069" izz="0.0022936" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.04" length="0.06"/></geometry><material name="arm"/></visual>
  </link>
  <joint name="arm_joint_2" type="revolute"><parent link="arm_link_1"/><child link="arm_link_2"/><origin xyz="0 0 0.06" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.199114857512855" upper="2.199114857512855" effort="100" velocity="10"/><dynamics damping="0.12"/></joint>
  <link name="arm_link_2">
    <inertial><origin xyz="0.0095 0 0"/><mass value="0.633"/><inertia ixx="9.495e-05" iyy="6.65177e-05" izz="6.65177e-05" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0095 0 0"/><geometry><box size="0.019 0.03 0.03"/></geometry><material name="arm"/></visual>
  </link>
  <joint name="arm_joint_3" type="revolute"><parent link="arm_link_2"/><child link="arm_link_3"/><origin xyz="0.019 0 0"/><axis xyz="0 0 1"/><limit lower="-1.8849555921538759" upper="1.8849555921538759" effort="100" velocity="10"/><dynamics damping="0.12"/></joint>
  <link name="arm_link_3">
    <inertial><origin xyz="0.0695 0 0"/><mass value="0.79"/><inertia ixx="8.22917e-05" iyy="0.00131311" izz="0.00131311" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0695 0 0"/><geometry><box size="0.139 0.025 0.025"/></geometry><material name="arm"/></visual>
  </link>
  <link name="end_effector"/>
  <joint name="end_effector_joint" type="fixed"><parent link="arm_link_3"/><child link="end_effector"/><origin xyz="0.139 0 0"/></joint>
</robot>

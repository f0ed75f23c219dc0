<?xml version="1.0"?>
<!-- Generated from impaired_loco/assets/go1.xml by impaired_loco/urdf.py (python -m impaired_loco.urdf, write option); do not edit by hand. -->
<robot name="go1">
  <link name="base_link" />
  <link name="trunk">
    <inertial>
      <origin xyz="0.0223 0.002 -0.0005" rpy="0 0 0" />
      <mass value="5.204" />
      <inertia ixx="0.016812826" ixy="-0.000229676" ixz="-0.000294553" iyy="0.063009547" iyz="-4.1873e-05" izz="0.071654727" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.25 0.08 0.114" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.25 0.08 0.114" />
      </geometry>
    </collision>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.01 0.12 0.1" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.01 0.12 0.1" />
      </geometry>
    </collision>
  </link>
  <link name="FR_hip">
    <inertial>
      <origin xyz="-0.0049166 0.00762615 -8.865e-05" rpy="0 0 0" />
      <mass value="0.68" />
      <inertia ixx="0.00039938" ixy="1.459e-05" ixz="1.246e-06" iyy="0.000733419" iyz="-1.575e-06" izz="0.000468422" />
    </inertial>
  </link>
  <link name="FR_thigh">
    <inertial>
      <origin xyz="-0.00304722 0.019315 -0.0305004" rpy="0 0 0" />
      <mass value="1.009" />
      <inertia ixx="0.004598798" ixy="-6.1374e-05" ixz="-0.00022753" iyy="0.004689223" iyz="-0.000610808" izz="0.000817448" />
    </inertial>
  </link>
  <link name="FR_calf">
    <inertial>
      <origin xyz="0.00429862 0.000976676 -0.146197" rpy="0 0 0" />
      <mass value="0.195862" />
      <inertia ixx="0.001484489" ixy="-6.19e-07" ixz="-1.772e-05" iyy="0.001497636" iyz="-3.566e-06" izz="3.6068e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
    </collision>
  </link>
  <link name="FL_hip">
    <inertial>
      <origin xyz="-0.0049166 -0.00762615 -8.865e-05" rpy="0 0 0" />
      <mass value="0.68" />
      <inertia ixx="0.00039938" ixy="-1.459e-05" ixz="1.246e-06" iyy="0.000733419" iyz="1.575e-06" izz="0.000468422" />
    </inertial>
  </link>
  <link name="FL_thigh">
    <inertial>
      <origin xyz="-0.00304722 -0.019315 -0.0305004" rpy="0 0 0" />
      <mass value="1.009" />
      <inertia ixx="0.004598798" ixy="6.1374e-05" ixz="-0.00022753" iyy="0.004689223" iyz="0.000610808" izz="0.000817448" />
    </inertial>
  </link>
  <link name="FL_calf">
    <inertial>
      <origin xyz="0.00429862 0.000976676 -0.146197" rpy="0 0 0" />
      <mass value="0.195862" />
      <inertia ixx="0.001484489" ixy="-6.19e-07" ixz="-1.772e-05" iyy="0.001497636" iyz="-3.566e-06" izz="3.6068e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
    </collision>
  </link>
  <link name="RR_hip">
    <inertial>
      <origin xyz="0.0049166 0.00762615 -8.865e-05" rpy="0 0 0" />
      <mass value="0.68" />
      <inertia ixx="0.00039938" ixy="-1.459e-05" ixz="-1.246e-06" iyy="0.000733419" iyz="-1.575e-06" izz="0.000468422" />
    </inertial>
  </link>
  <link name="RR_thigh">
    <inertial>
      <origin xyz="-0.00304722 0.019315 -0.0305004" rpy="0 0 0" />
      <mass value="1.009" />
      <inertia ixx="0.004598798" ixy="-6.1374e-05" ixz="-0.00022753" iyy="0.004689223" iyz="-0.000610808" izz="0.000817448" />
    </inertial>
  </link>
  <link name="RR_calf">
    <inertial>
      <origin xyz="0.00429862 0.000976676 -0.146197" rpy="0 0 0" />
      <mass value="0.195862" />
      <inertia ixx="0.001484489" ixy="-6.19e-07" ixz="-1.772e-05" iyy="0.001497636" iyz="-3.566e-06" izz="3.6068e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
    </collision>
  </link>
  <link name="RL_hip">
    <inertial>
      <origin xyz="0.0049166 -0.00762615 -8.865e-05" rpy="0 0 0" />
      <mass value="0.68" />
      <inertia ixx="0.00039938" ixy="1.459e-05" ixz="-1.246e-06" iyy="0.000733419" iyz="1.575e-06" izz="0.000468422" />
    </inertial>
  </link>
  <link name="RL_thigh">
    <inertial>
      <origin xyz="-0.00304722 -0.019315 -0.0305004" rpy="0 0 0" />
      <mass value="1.009" />
      <inertia ixx="0.004598798" ixy="6.1374e-05" ixz="-0.00022753" iyy="0.004689223" iyz="0.000610808" izz="0.000817448" />
    </inertial>
  </link>
  <link name="RL_calf">
    <inertial>
      <origin xyz="0.00429862 0.000976676 -0.146197" rpy="0 0 0" />
      <mass value="0.195862" />
      <inertia ixx="0.001484489" ixy="-6.19e-07" ixz="-1.772e-05" iyy="0.001497636" iyz="-3.566e-06" izz="3.6068e-05" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
      <material name="dark">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.213" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.023" />
      </geometry>
    </collision>
  </link>
  <joint name="base_to_trunk" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0" />
    <parent link="base_link" />
    <child link="trunk" />
  </joint>
  <joint name="FR_hip_joint" type="revolute">
    <origin xyz="0.1881 -0.04675 0" rpy="0 0 0" />
    <parent link="trunk" />
    <child link="FR_hip" />
    <axis xyz="1 0 0" />
    <limit lower="-0.863" upper="0.863" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="FR_thigh_joint" type="revolute">
    <origin xyz="0 -0.08 0" rpy="0 0 0" />
    <parent link="FR_hip" />
    <child link="FR_thigh" />
    <axis xyz="0 1 0" />
    <limit lower="-0.686" upper="4.501" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="FR_calf_joint" type="revolute">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="FR_thigh" />
    <child link="FR_calf" />
    <axis xyz="0 1 0" />
    <limit lower="-2.818" upper="-0.888" effort="35.55" velocity="20.06" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="FL_hip_joint" type="revolute">
    <origin xyz="0.1881 0.04675 0" rpy="0 0 0" />
    <parent link="trunk" />
    <child link="FL_hip" />
    <axis xyz="1 0 0" />
    <limit lower="-0.863" upper="0.863" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="FL_thigh_joint" type="revolute">
    <origin xyz="0 0.08 0" rpy="0 0 0" />
    <parent link="FL_hip" />
    <child link="FL_thigh" />
    <axis xyz="0 1 0" />
    <limit lower="-0.686" upper="4.501" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="FL_calf_joint" type="revolute">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="FL_thigh" />
    <child link="FL_calf" />
    <axis xyz="0 1 0" />
    <limit lower="-2.818" upper="-0.888" effort="35.55" velocity="20.06" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RR_hip_joint" type="revolute">
    <origin xyz="-0.1881 -0.04675 0" rpy="0 0 0" />
    <parent link="trunk" />
    <child link="RR_hip" />
    <axis xyz="1 0 0" />
    <limit lower="-0.863" upper="0.863" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RR_thigh_joint" type="revolute">
    <origin xyz="0 -0.08 0" rpy="0 0 0" />
    <parent link="RR_hip" />
    <child link="RR_thigh" />
    <axis xyz="0 1 0" />
    <limit lower="-0.686" upper="4.501" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RR_calf_joint" type="revolute">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="RR_thigh" />
    <child link="RR_calf" />
    <axis xyz="0 1 0" />
    <limit lower="-2.818" upper="-0.888" effort="35.55" velocity="20.06" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RL_hip_joint" type="revolute">
    <origin xyz="-0.1881 0.04675 0" rpy="0 0 0" />
    <parent link="trunk" />
    <child link="RL_hip" />
    <axis xyz="1 0 0" />
    <limit lower="-0.863" upper="0.863" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RL_thigh_joint" type="revolute">
    <origin xyz="0 0.08 0" rpy="0 0 0" />
    <parent link="RL_hip" />
    <child link="RL_thigh" />
    <axis xyz="0 1 0" />
    <limit lower="-0.686" upper="4.501" effort="23.7" velocity="30.1" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <joint name="RL_calf_joint" type="revolute">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="RL_thigh" />
    <child link="RL_calf" />
    <axis xyz="0 1 0" />
    <limit lower="-2.818" upper="-0.888" effort="35.55" velocity="20.06" />
    <dynamics damping="0.1" friction="0.2" />
  </joint>
  <link name="FR_foot" />
  <joint name="FR_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="FR_calf" />
    <child link="FR_foot" />
  </joint>
  <link name="FL_foot" />
  <joint name="FL_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="FL_calf" />
    <child link="FL_foot" />
  </joint>
  <link name="RR_foot" />
  <joint name="RR_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="RR_calf" />
    <child link="RR_foot" />
  </joint>
  <link name="RL_foot" />
  <joint name="RL_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.213" rpy="0 0 0" />
    <parent link="RL_calf" />
    <child link="RL_foot" />
  </joint>
  <link name="imu" />
  <joint name="imu_fixed" type="fixed">
    <origin xyz="-0.01592 -0.06659 -0.00617" rpy="0 0 0" />
    <parent link="trunk" />
    <child link="imu" />
  </joint>
</robot>

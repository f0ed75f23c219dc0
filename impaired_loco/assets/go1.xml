<!--
  Unitree Go1, written by this project from the physical parameters of mujoco_menagerie unitree_go1
  (bodies, inertials, joint ranges, collision primitives; see shared/facts/go1_model.md). No meshes.

  Differences from the menagerie model, on purpose:
  * Actuators are torque motors (ctrl = joint torque, limited to the URDF effort). The PD law
    tau = kp (q* - q) + kd (dq* - dq) + tau_ff is computed by the controller, as on the Go1 motor board;
    training turns these motors into the same PD law inside MuJoCo at load time (impaired_loco.model).
  * Joint damping is the passive gearbox viscosity only (0.1 N m s/rad). Menagerie's 1-2 N m s/rad stand in
    for the motor's kd, which our PD law already applies; keeping them would damp a zero-torque joint.
  * Armature is the reflected rotor inertia (rotor 1.11842e-4 kg m^2 x gear 6^2 or 9^2), as mjlab derives it.
  * IMU site at the URDF IMU link offset; timestep 0.004 s, the physics rate of training and the sim bridge.
  * Sensors for what the robot measures (gyro, accelerometer, foot force) plus ground truth used only by
    training rewards and the simulator (trunk velocity, foot positions and velocities).
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" cone="elliptic" impratio="100"/>

  <default>
    <default class="go1">
      <geom friction="0.6" margin="0.001" condim="1"/>
      <joint axis="0 1 0" damping="0.1" armature="0.00403" frictionloss="0.2"/>
      <motor ctrllimited="true"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
        <motor ctrlrange="-23.7 23.7"/>
      </default>
      <default class="hip">
        <joint range="-0.686 4.501"/>
        <motor ctrlrange="-23.7 23.7"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888" armature="0.00906"/>
        <motor ctrlrange="-35.55 35.55"/>
      </default>
      <default class="collision">
        <geom group="3" type="capsule" rgba="0.2 0.2 0.2 1"/>
        <default class="hip_right1">
          <geom size="0.046 0.02" pos="0 -0.045 0" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="hip_right2">
          <geom size="0.031 0.02" pos="0 -0.065 0" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="hip_right3">
          <geom size="0.046 0.02" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="hip_left1">
          <geom size="0.046 0.02" pos="0 0.045 0" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="hip_left2">
          <geom size="0.031 0.02" pos="0 0.065 0" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="hip_left3">
          <geom size="0.046 0.02" quat="1 1 0 0" type="cylinder"/>
        </default>
        <default class="thigh1">
          <geom size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
        </default>
        <default class="thigh2">
          <geom size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
        </default>
        <default class="thigh3">
          <geom size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
        </default>
        <default class="calf1">
          <geom size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
        </default>
        <default class="calf2">
          <geom size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
        </default>
        <default class="foot">
          <geom type="sphere" size="0.023" pos="0 0 -0.213" priority="1" solimp="0.015 1 0.031"
                condim="6" friction="0.8 0.02 0.01" rgba="0.5 0.5 0.5 1"/>
        </default>
      </default>
      <default class="foot_site">
        <!-- Slightly larger than the foot sphere so that the touch sensor sees every foot contact. -->
        <site type="sphere" size="0.03" pos="0 0 -0.213" group="5"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.445" childclass="go1">
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
                diaginertia="0.0716565 0.0630105 0.0168101"/>
      <freejoint name="root"/>
      <geom class="collision" type="box" size="0.125 0.04 0.057"/>
      <geom class="collision" type="cylinder" quat="1 0 1 0" pos="0 -0.04 0" size="0.058 0.125"/>
      <geom class="collision" type="cylinder" quat="1 0 1 0" pos="0 0.04 0" size="0.058 0.125"/>
      <geom class="collision" type="box" pos="0.25 0 0" size="0.005 0.06 0.05"/>
      <geom class="collision" pos="0.25 0.06 -0.01" size="0.009 0.035"/>
      <geom class="collision" pos="0.25 -0.06 -0.01" size="0.009 0.035"/>
      <geom class="collision" pos="0.25 0 -0.05" size="0.01 0.06" quat="1 1 0 0"/>
      <geom class="collision" pos="0.255 0 0.0355" size="0.021 0.052" quat="1 1 0 0"/>
      <site name="imu" pos="-0.01592 -0.06659 -0.00617"/>
      <site name="head" pos="0.3 0 0" size="0.02"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom class="hip_right1"/>
        <geom class="hip_right2"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383"
                    mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom class="thigh1"/>
          <geom class="thigh2"/>
          <geom class="thigh3"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom class="calf1"/>
            <geom class="calf2"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" class="foot_site"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="hip_left1"/>
        <geom class="hip_left2"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243"
                    mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom class="thigh1"/>
          <geom class="thigh2"/>
          <geom class="thigh3"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom class="calf1"/>
            <geom class="calf2"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" class="foot_site"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="hip_right1"/>
        <geom class="hip_right2"/>
        <geom class="hip_right3"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383"
                    mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom class="thigh1"/>
          <geom class="thigh2"/>
          <geom class="thigh3"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom class="calf1"/>
            <geom class="calf2"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" class="foot_site"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="hip_left1"/>
        <geom class="hip_left2"/>
        <geom class="hip_left3"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243"
                    mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom class="thigh1"/>
          <geom class="thigh2"/>
          <geom class="thigh3"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom class="calf1"/>
            <geom class="calf2"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" class="foot_site"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <motor name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <sensor>
    <!-- Measured on the robot. -->
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    <touch name="FR_foot_force" site="FR_foot"/>
    <touch name="FL_foot_force" site="FL_foot"/>
    <touch name="RR_foot_force" site="RR_foot"/>
    <touch name="RL_foot_force" site="RL_foot"/>
    <!-- Ground truth: training rewards, the critic and the simulator's odometry only. -->
    <velocimeter name="trunk_linvel" site="imu"/>
    <framepos name="FR_foot_pos" objtype="site" objname="FR_foot"/>
    <framepos name="FL_foot_pos" objtype="site" objname="FL_foot"/>
    <framepos name="RR_foot_pos" objtype="site" objname="RR_foot"/>
    <framepos name="RL_foot_pos" objtype="site" objname="RL_foot"/>
    <framelinvel name="FR_foot_vel" objtype="site" objname="FR_foot"/>
    <framelinvel name="FL_foot_vel" objtype="site" objname="FL_foot"/>
    <framelinvel name="RR_foot_vel" objtype="site" objname="RR_foot"/>
    <framelinvel name="RL_foot_vel" objtype="site" objname="RL_foot"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.278 1 0 0 0  -0.1 0.9 -1.8  0.1 0.9 -1.8  -0.1 0.9 -1.8  0.1 0.9 -1.8"/>
  </keyframe>
</mujoco>

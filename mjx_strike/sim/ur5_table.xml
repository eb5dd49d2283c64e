<!--
  UR5 (CB3) striking a box on a 0.5 m x 0.5 m table, with two movable obstacles.

  World frame = table frame: origin at the centre of the table top, x right, y away from the
  robot, z up. Arm bodies follow the UR5 standard DH table exactly: each child body sits at
  (a_i, 0, d_i) with orientation Rx(alpha_i) in its parent's frame, and every joint turns about its
  body's z axis, so the joint zero is the DH zero.

  Collision bits: objects (target, obstacles) have contype 1 / conaffinity 1 and collide with each
  other; the table and the striking sphere have contype 1 / conaffinity 0, so they touch objects
  only and never each other. Arm links and gripper fingers do not collide at all.

  Each obstacle body carries a box geom and a 16-sided prism mesh for cylinders (MJX refuses
  box-cylinder pairs). The scene code scales and parks the geom a scene does not use.
-->
<mujoco model="ur5_table">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" iterations="20" ls_iterations="10"
          cone="pyramidal">
    <flag warmstart="enable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" density="0" friction="1.1 0.005 0.0001"
          solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <default class="object">
      <geom contype="1" conaffinity="1" condim="3" friction="0.5 0.005 0.0001"/>
    </default>
    <default class="arm">
      <joint damping="0.5" armature="0.2" range="-6.283185 6.283185"/>
      <geom type="capsule" rgba="0.7 0.7 0.75 1"/>
      <position kp="3000" kv="100" inheritrange="1"/>
    </default>
    <default class="arm_wrist">
      <joint damping="0.5" armature="0.1" range="-6.283185 6.283185"/>
      <position kp="1000" kv="15" inheritrange="1"/>
    </default>
  </default>

  <asset>
    <mesh name="obstacle0_cylinder_mesh" scale="0.025 0.025 0.02" vertex="1.000000 0.000000 -1  0.923880 0.382683 -1  0.707107 0.707107 -1  0.382683 0.923880 -1  0.000000 1.000000 -1  -0.382683 0.923880 -1  -0.707107 0.707107 -1  -0.923880 0.382683 -1  -1.000000 0.000000 -1  -0.923880 -0.382683 -1  -0.707107 -0.707107 -1  -0.382683 -0.923880 -1  -0.000000 -1.000000 -1  0.382683 -0.923880 -1  0.707107 -0.707107 -1  0.923880 -0.382683 -1  1.000000 0.000000 1  0.923880 0.382683 1  0.707107 0.707107 1  0.382683 0.923880 1  0.000000 1.000000 1  -0.382683 0.923880 1  -0.707107 0.707107 1  -0.923880 0.382683 1  -1.000000 0.000000 1  -0.923880 -0.382683 1  -0.707107 -0.707107 1  -0.382683 -0.923880 1  -0.000000 -1.000000 1  0.382683 -0.923880 1  0.707107 -0.707107 1  0.923880 -0.382683 1"/>
    <mesh name="obstacle1_cylinder_mesh" scale="0.025 0.025 0.02" vertex="1.000000 0.000000 -1  0.923880 0.382683 -1  0.707107 0.707107 -1  0.382683 0.923880 -1  0.000000 1.000000 -1  -0.382683 0.923880 -1  -0.707107 0.707107 -1  -0.923880 0.382683 -1  -1.000000 0.000000 -1  -0.923880 -0.382683 -1  -0.707107 -0.707107 -1  -0.382683 -0.923880 -1  -0.000000 -1.000000 -1  0.382683 -0.923880 -1  0.707107 -0.707107 -1  0.923880 -0.382683 -1  1.000000 0.000000 1  0.923880 0.382683 1  0.707107 0.707107 1  0.382683 0.923880 1  0.000000 1.000000 1  -0.382683 0.923880 1  -0.707107 0.707107 1  -0.923880 0.382683 1  -1.000000 0.000000 1  -0.923880 -0.382683 1  -0.707107 -0.707107 1  -0.382683 -0.923880 1  -0.000000 -1.000000 1  0.382683 -0.923880 1  0.707107 -0.707107 1  0.923880 -0.382683 1"/>
  </asset>

  <worldbody>
    <light pos="0 -0.4 1.5" dir="0 0.3 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="top" pos="0 0 1.2" xyaxes="1 0 0 0 1 0" fovy="28"/>
    <camera name="side" pos="0.9 -0.9 0.8" xyaxes="0.707 0.707 0 -0.35 0.35 0.87" fovy="45"/>

    <!-- The table top is the plane z = 0; the visual slab below shows its 0.5 m extent. -->
    <geom name="table" type="plane" size="0.25 0.25 0.01" contype="1" conaffinity="0"
          rgba="0.55 0.45 0.35 1"/>
    <geom name="table_slab" type="box" pos="0 0 -0.02" size="0.25 0.25 0.019" rgba="0.45 0.35 0.25 1"/>
    <geom name="pedestal" type="cylinder" pos="0 -0.42 -0.2" size="0.07 0.2" rgba="0.3 0.3 0.3 1"/>

    <body name="ur5_base" pos="0 -0.42 0">
      <geom type="cylinder" size="0.06 0.04" pos="0 0 0.04" rgba="0.2 0.2 0.25 1"/>
      <body name="shoulder_link" gravcomp="1">
        <inertial pos="0 0 0" mass="3.7" diaginertia="0.0102 0.0102 0.0067"/>
        <joint name="shoulder_pan_joint" class="arm" axis="0 0 1"/>
        <geom class="arm" fromto="0 0 0 0 0 0.089159" size="0.06"/>
        <body name="upper_arm_link" pos="0 0 0.089159" quat="0.7071068 0.7071068 0 0" gravcomp="1">
          <inertial pos="-0.2125 0 0.136" mass="8.393" diaginertia="0.0151 0.2264 0.2264"/>
          <joint name="shoulder_lift_joint" class="arm" axis="0 0 1"/>
          <geom class="arm" fromto="0 0 0.136 -0.425 0 0.136" size="0.055"/>
          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <inertial pos="-0.196 0 0.0165" mass="2.275" diaginertia="0.0041 0.0312 0.0312"/>
            <joint name="elbow_joint" class="arm" axis="0 0 1" range="-3.141593 3.141593"/>
            <geom class="arm" fromto="0 0 0.0165 -0.39225 0 0.0165" size="0.045"/>
            <body name="wrist_1_link" pos="-0.39225 0 0" gravcomp="1">
              <inertial pos="0 0 0.093" mass="1.219" diaginertia="0.0025 0.0025 0.0022"/>
              <joint name="wrist_1_joint" class="arm_wrist" axis="0 0 1"/>
              <geom class="arm" fromto="0 0 0 0 0 0.10915" size="0.04"/>
              <body name="wrist_2_link" pos="0 0 0.10915" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                <inertial pos="0 0 0.0473" mass="1.219" diaginertia="0.0025 0.0025 0.0022"/>
                <joint name="wrist_2_joint" class="arm_wrist" axis="0 0 1"/>
                <geom class="arm" fromto="0 0 0 0 0 0.09465" size="0.04"/>
                <body name="wrist_3_link" pos="0 0 0.09465" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
                  <inertial pos="0 0 0.03" mass="0.9" diaginertia="0.002 0.002 0.001"/>
                  <joint name="wrist_3_joint" class="arm_wrist" axis="0 0 1"/>
                  <geom class="arm" fromto="0 0 0 0 0 0.0823" size="0.038"/>
                  <!-- Flange = DH frame 6; the gripper hangs along its +z. -->
                  <body name="flange" pos="0 0 0.0823">
                    <geom name="gripper_palm" type="box" pos="0 0 0.03" size="0.045 0.02 0.03"
                          rgba="0.15 0.15 0.15 1"/>
                    <geom name="finger_left" type="box" pos="0 -0.006 0.1" size="0.012 0.005 0.04"
                          rgba="0.25 0.25 0.25 1"/>
                    <geom name="finger_right" type="box" pos="0 0.006 0.1" size="0.012 0.005 0.04"
                          rgba="0.25 0.25 0.25 1"/>
                    <!-- The striking part: a sphere at the closed fingertips. -->
                    <geom name="tip_geom" type="sphere" pos="0 0 0.15" size="0.01" contype="1"
                          conaffinity="0" condim="3" priority="1" friction="0.3 0.005 0.0001"
                          rgba="0.9 0.3 0.1 1"/>
                    <site name="tip" pos="0 0 0.15" size="0.004"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <body name="target" pos="0 0 0.015">
      <freejoint name="target_joint"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0003"/>
      <geom name="target_geom" class="object" type="box" size="0.05 0.045 0.015" rgba="0.1 0.5 0.9 1"/>
    </body>
    <body name="obstacle0" pos="0.1 0.1 0.02">
      <freejoint name="obstacle0_joint"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00004 0.00004"/>
      <geom name="obstacle0_box" class="object" type="box" size="0.025 0.025 0.02" rgba="0.9 0.7 0.1 1"/>
      <geom name="obstacle0_cylinder" class="object" type="mesh" mesh="obstacle0_cylinder_mesh"
            pos="0 0 2" rgba="0.2 0.8 0.3 1"/>
    </body>
    <body name="obstacle1" pos="-0.1 0.1 0.02">
      <freejoint name="obstacle1_joint"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="0.00004 0.00004 0.00004"/>
      <geom name="obstacle1_box" class="object" type="box" size="0.025 0.025 0.02" pos="0 0 2"
            rgba="0.9 0.7 0.1 1"/>
      <geom name="obstacle1_cylinder" class="object" type="mesh" mesh="obstacle1_cylinder_mesh"
            rgba="0.2 0.8 0.3 1"/>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan_joint" class="arm"/>
    <position name="shoulder_lift" joint="shoulder_lift_joint" class="arm"/>
    <position name="elbow" joint="elbow_joint" class="arm"/>
    <position name="wrist_1" joint="wrist_1_joint" class="arm_wrist"/>
    <position name="wrist_2" joint="wrist_2_joint" class="arm_wrist"/>
    <position name="wrist_3" joint="wrist_3_joint" class="arm_wrist"/>
  </actuator>
</mujoco>

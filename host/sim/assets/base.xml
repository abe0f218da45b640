<!-- The table-top arm of ltm-sim. World frame: z up, metres; the table top is z = 0 and the
     arm's base stands at the origin, reaching along +y. Each task adds its objects where the
     @OBJECTS@ marker is (see src/scene.rs). -->
<mujoco model="ltm-arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <size memory="8M"/>
  <statistic center="0 0.45 0.1" extent="1.2"/>

  <visual>
    <!-- offsamples 0 and no shadow map: llvmpipe renders 64 px frames at hundreds of fps -->
    <global offwidth="128" offheight="128"/>
    <quality shadowsize="0" offsamples="0"/>
    <map znear="0.02" zfar="5"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.62 0.7" rgb2="0.18 0.2 0.24" width="32" height="32"/>
    <texture name="wood" type="2d" builtin="checker" rgb1="0.62 0.47 0.32" rgb2="0.58 0.44 0.3" width="64" height="64"/>
    <material name="table" texture="wood" texrepeat="4 4" specular="0.05"/>
    <material name="floor" rgba="0.32 0.33 0.35 1" specular="0"/>
    <material name="arm" rgba="0.86 0.86 0.88 1" specular="0.2"/>
    <material name="joint" rgba="0.25 0.27 0.3 1" specular="0.2"/>
    <material name="finger" rgba="0.15 0.15 0.17 1" specular="0.1"/>
  </asset>

  <default>
    <geom solref="0.005 1" solimp="0.95 0.99 0.001" friction="1 0.005 0.0001"/>
    <default class="link">
      <geom contype="0" conaffinity="0" material="arm" group="1"/>
    </default>
    <default class="finger">
      <geom type="box" material="finger" contype="3" conaffinity="3" condim="4" friction="1.5 0.01 0.001" solref="0.003 1"/>
    </default>
    <joint damping="1" armature="0.01"/>
    <position ctrlrange="-6.3 6.3"/>
    <!-- Moving parts of fixtures (buttons, doors, drawers, levers) collide only with the
         gripper (contype/conaffinity bit 2), not with their own static housings. -->
    <default class="moving">
      <geom contype="2" conaffinity="2"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0.4 1.8" dir="0 0 -1" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0.4 -0.75" size="3 3 0.1" material="floor"/>
    <body name="table" pos="0 0.4 0">
      <geom name="table_top" type="box" pos="0 0 -0.02" size="0.6 0.55 0.02" material="table"/>
      <geom type="box" pos="0.55 0.5 -0.385" size="0.025 0.025 0.365" material="joint" contype="0" conaffinity="0"/>
      <geom type="box" pos="-0.55 0.5 -0.385" size="0.025 0.025 0.365" material="joint" contype="0" conaffinity="0"/>
      <geom type="box" pos="0.55 -0.5 -0.385" size="0.025 0.025 0.365" material="joint" contype="0" conaffinity="0"/>
      <geom type="box" pos="-0.55 -0.5 -0.385" size="0.025 0.025 0.365" material="joint" contype="0" conaffinity="0"/>
    </body>
    <body name="ws_center" pos="0 0.45 0.05"/>

    <camera name="corner_left" mode="targetbody" target="ws_center" pos="-0.62 0.08 0.62" fovy="45"/>
    <camera name="corner_right" mode="targetbody" target="ws_center" pos="0.62 0.08 0.62" fovy="45"/>
    <!-- top: nearly top-down (tilted 0.3 rad towards the robot, so the gripper does not hide what
         it handles), 0.8 m from the workspace centre; image up is away from the robot -->
    <camera name="top" pos="0 0.766 0.814" xyaxes="1 0 0 0 0.9553 -0.2955" fovy="45"/>

    <!-- 5-DOF arm: yaw, shoulder, elbow, wrist pitch, wrist roll; links 0.4 m. Gravity is
         compensated on the arm so the position servos track without sag. -->
    <body name="arm_base" pos="0 0 0" gravcomp="1">
      <joint name="yaw" axis="0 0 1" range="-2.5 2.5" damping="4"/>
      <inertial pos="0 0 0.07" mass="2" diaginertia="0.01 0.01 0.01"/>
      <geom class="link" type="cylinder" pos="0 0 0.06" size="0.07 0.06" material="joint"/>
      <geom class="link" type="cylinder" pos="0 0 0.15" size="0.045 0.03" euler="0 1.5708 0"/>
      <body name="upper_arm" pos="0 0 0.15" gravcomp="1">
        <joint name="shoulder" axis="1 0 0" range="-0.6 2.8" damping="4"/>
        <inertial pos="0 0.2 0" mass="1" diaginertia="0.015 0.002 0.015"/>
        <geom class="link" type="capsule" fromto="0 0.02 0 0 0.38 0" size="0.035"/>
        <geom class="link" type="cylinder" pos="0 0.4 0" size="0.04 0.028" euler="0 1.5708 0" material="joint"/>
        <body name="forearm" pos="0 0.4 0" gravcomp="1">
          <joint name="elbow" axis="1 0 0" range="-3.0 0.3" damping="3"/>
          <inertial pos="0 0.2 0" mass="0.8" diaginertia="0.012 0.0015 0.012"/>
          <geom class="link" type="capsule" fromto="0 0.02 0 0 0.38 0" size="0.028"/>
          <geom class="link" type="cylinder" pos="0 0.4 0" size="0.032 0.024" euler="0 1.5708 0" material="joint"/>
          <body name="wrist" pos="0 0.4 0" gravcomp="1">
            <joint name="wrist_pitch" axis="1 0 0" range="-3.5 3.5" damping="1"/>
            <inertial pos="0 0.03 0" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
            <geom class="link" type="cylinder" fromto="0 0 0 0 0.04 0" size="0.025" material="joint"/>
            <body name="hand" pos="0 0.04 0" gravcomp="1">
              <joint name="wrist_roll" axis="0 1 0" range="-3.2 3.2" damping="1"/>
              <inertial pos="0 0.02 0" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
              <geom name="palm" type="box" contype="0" conaffinity="0" pos="0 0.02 0" size="0.055 0.012 0.022" material="arm" group="1"/>
              <!-- the palm collides only where the closed fingers meet it (group 3: not drawn) -->
              <geom name="palm_collision" type="box" contype="3" conaffinity="3" pos="0 0.02 0" size="0.02 0.012 0.018" group="3" rgba="0 0 0 0"/>
              <site name="ee" pos="0 0.092 0" size="0.006" rgba="1 0 0 0" group="4"/>
              <body name="finger_left" pos="0 0.032 0" gravcomp="1">
                <joint name="finger_left" type="slide" axis="-1 0 0" range="0 0.045" damping="2"/>
                <inertial pos="0 0.03 0" mass="0.05" diaginertia="0.00002 0.00002 0.00002"/>
                <geom name="finger_left" class="finger" pos="-0.008 0.03 0" size="0.006 0.03 0.016"/>
              </body>
              <body name="finger_right" pos="0 0.032 0" gravcomp="1">
                <joint name="finger_right" type="slide" axis="1 0 0" range="0 0.045" damping="2"/>
                <inertial pos="0 0.03 0" mass="0.05" diaginertia="0.00002 0.00002 0.00002"/>
                <geom name="finger_right" class="finger" pos="0.008 0.03 0" size="0.006 0.03 0.016"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- @OBJECTS@ -->
  </worldbody>

  <contact>
    <exclude body1="finger_left" body2="finger_right"/>
    <exclude body1="hand" body2="finger_left"/>
    <exclude body1="hand" body2="finger_right"/>
  </contact>

  <actuator>
    <position name="yaw" joint="yaw" kp="600" kv="60"/>
    <position name="shoulder" joint="shoulder" kp="900" kv="80"/>
    <position name="elbow" joint="elbow" kp="700" kv="60"/>
    <position name="wrist_pitch" joint="wrist_pitch" kp="150" kv="10"/>
    <position name="wrist_roll" joint="wrist_roll" kp="60" kv="4"/>
    <position name="finger_left" joint="finger_left" kp="400" kv="10" ctrlrange="0 0.045" forcerange="-12 12"/>
    <position name="finger_right" joint="finger_right" kp="400" kv="10" ctrlrange="0 0.045" forcerange="-12 12"/>
  </actuator>
</mujoco>

<!--
  DIJE humanoid upper body, modelled on the musculoskeletal humanoid Musashi of the DIJE paper:
  a torso on a fixed stand, a 2-joint neck (pan, tilt) carrying the head camera, and two
  7-joint arms with simple hands. Adult dimensions (shoulder height 1.40 m, upper arm 0.30 m,
  forearm 0.26 m, hand 0.18 m) and human joint ranges.

  Frames: the robot faces +x, +y is its left, +z up. With every joint at 0 the arms hang down.
  Joint signs: *_shoulder_p > 0 raises the arm forward, *_shoulder_r > 0 abducts (outward),
  *_shoulder_y > 0 rotates the upper arm inward (towards the chest) for either arm,
  *_elbow_p > 0 flexes, neck_p > 0 looks down, neck_y > 0 looks left.

  Position actuators (named after their joints) model the paper's joint-angle controllers;
  gravity compensation on the arms models their gravity feed-forward, so a held target is held.
  Sites (group 4, not rendered): {l,r}_elbow, {l,r}_wrist, {l,r}_hand (palm centre) and
  {l,r}_grip: the tool attachment frames (Menagerie's attachment_site): origin 1 cm below the
  palm centre, z out of the fist along the fingers (the approach direction), x towards the
  thumb, y through the palm; a tool file's "grip" site lands on it.
-->
<mujoco model="dije_humanoid">
  <compiler angle="radian" autolimits="true"/>

  <asset>
    <texture name="robot_shell" type="cube" file="textures/robot_shell.png"/>
    <texture name="robot_joint" type="cube" file="textures/robot_joint.png"/>
    <material name="shell" texture="robot_shell" texuniform="true" texrepeat="6 6" specular="0.2"/>
    <material name="joint" texture="robot_joint" texuniform="true" texrepeat="6 6" specular="0.1"/>
  </asset>

  <default>
    <default class="dije">
      <joint damping="0.2" armature="0.05"/>
      <position inheritrange="1"/>
      <site group="4" size="0.012" rgba="1 0 0 1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" material="shell"/>
        <default class="visual_joint">
          <geom material="joint"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" density="1000" rgba="0.8 0.2 0.2 0.5"/>
      </default>
      <default class="shoulder">
        <joint damping="1"/>
        <position kp="150" kv="12"/>
      </default>
      <default class="elbow">
        <joint damping="0.5"/>
        <position kp="80" kv="6"/>
      </default>
      <default class="wrist">
        <joint damping="0.1" armature="0.02"/>
        <position kp="15" kv="1"/>
      </default>
      <default class="neck">
        <joint damping="0.5"/>
        <position kp="40" kv="3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="dije">
      <geom name="stand_visual" class="visual_joint" type="cylinder" size="0.05 0.43" pos="0 0 0.43"/>
      <geom name="stand_foot" class="visual_joint" type="cylinder" size="0.25 0.02" pos="0 0 0.02"/>
      <body name="torso" pos="0 0 0.95">
        <geom name="pelvis_visual" class="visual" type="capsule" size="0.13" fromto="0 -0.05 0 0 0.05 0"/>
        <geom name="chest_visual" class="visual" type="box" size="0.1 0.15 0.2" pos="0 0 0.24"/>
        <geom name="shoulder_bar_visual" class="visual_joint" type="capsule" size="0.05"
              fromto="0 -0.15 0.45 0 0.15 0.45"/>
        <geom name="torso_collision" class="collision" type="box" size="0.1 0.12 0.22" pos="0 0 0.22"/>
        <body name="neck" pos="0 0 0.5" gravcomp="1">
          <joint name="neck_y" class="neck" axis="0 0 1" range="-1.2 1.2"/>
          <inertial pos="0 0 0.02" mass="0.5" diaginertia="0.001 0.001 0.001"/>
          <geom name="neck_visual" class="visual_joint" type="cylinder" size="0.04 0.05" pos="0 0 0.02"/>
          <body name="head" pos="0 0 0.07" gravcomp="1">
            <joint name="neck_p" class="neck" axis="0 1 0" range="-0.5 1.2"/>
            <inertial pos="0 0 0.1" mass="3" diaginertia="0.012 0.012 0.012"/>
            <geom name="head_visual" class="visual" type="sphere" size="0.1" pos="0 0 0.1"/>
            <geom name="camera_housing_visual" class="visual_joint" type="box" size="0.02 0.06 0.02"
                  pos="0.085 0 0.1"/>
            <camera name="head_cam" pos="0.11 0 0.1" xyaxes="0 -1 0 0 0 1" fovy="49.5"/>
          </body>
        </body>

        <body name="l_shoulder_link" pos="0 0.2 0.45">
          <joint name="l_shoulder_p" class="shoulder" axis="0 -1 0" range="-0.9 3.0"/>
          <inertial pos="0 0 0" mass="0.4" diaginertia="0.0005 0.0005 0.0005"/>
          <geom name="l_shoulder_visual" class="visual_joint" type="sphere" size="0.055"/>
          <body name="l_shoulder_r_link">
            <joint name="l_shoulder_r" class="shoulder" axis="1 0 0" range="-0.2 2.6"/>
            <inertial pos="0 0 0" mass="0.3" diaginertia="0.0004 0.0004 0.0004"/>
            <body name="l_upper_arm" gravcomp="1">
              <joint name="l_shoulder_y" class="shoulder" axis="0 0 -1" range="-1.4 1.4"/>
              <geom name="l_upper_arm_visual" class="visual" type="capsule" size="0.045" fromto="0 0 -0.03 0 0 -0.27"/>
              <geom name="l_upper_arm_collision" class="collision" type="capsule" size="0.045" fromto="0 0 -0.09 0 0 -0.21"/>
              <body name="l_forearm" pos="0 0 -0.3" gravcomp="1">
                <joint name="l_elbow_p" class="elbow" axis="0 -1 0" range="0 2.5"/>
                <inertial pos="0 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
                <geom name="l_elbow_visual" class="visual_joint" type="sphere" size="0.045"/>
                <site name="l_elbow"/>
                <body name="l_forearm_link" gravcomp="1">
                  <joint name="l_elbow_y" class="elbow" axis="0 0 -1" range="-1.5 1.5"/>
                  <geom name="l_forearm_visual" class="visual" type="capsule" size="0.037" fromto="0 0 -0.04 0 0 -0.23"/>
                  <geom name="l_forearm_collision" class="collision" type="capsule" size="0.037" fromto="0 0 -0.07 0 0 -0.22"/>
                  <body name="l_wrist_link" pos="0 0 -0.26" gravcomp="1">
                    <joint name="l_wrist_r" class="wrist" axis="1 0 0" range="-0.4 0.5"/>
                    <inertial pos="0 0 0" mass="0.1" diaginertia="0.0001 0.0001 0.0001"/>
                    <geom name="l_wrist_visual" class="visual_joint" type="sphere" size="0.03"/>
                    <site name="l_wrist"/>
                    <body name="l_hand" gravcomp="1">
                      <joint name="l_wrist_p" class="wrist" axis="0 -1 0" range="-1.2 1.2"/>
                      <geom name="l_palm_visual" class="visual" type="box" size="0.045 0.016 0.05" pos="0 0 -0.06"/>
                      <geom name="l_fingers_visual" class="visual" type="capsule" size="0.016"
                            fromto="-0.028 0 -0.115 0.028 0 -0.115"/>
                      <geom name="l_thumb_visual" class="visual_joint" type="capsule" size="0.012"
                            fromto="0.04 0 -0.04 0.055 0 -0.085"/>
                      <geom name="l_hand_collision" class="collision" type="box" size="0.045 0.02 0.065" pos="0 0 -0.07"/>
                      <site name="l_hand" pos="0 0 -0.07"/>
                      <site name="l_grip" pos="0 0 -0.08" quat="0 1 0 0"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>

        <body name="r_shoulder_link" pos="0 -0.2 0.45">
          <joint name="r_shoulder_p" class="shoulder" axis="0 -1 0" range="-0.9 3.0"/>
          <inertial pos="0 0 0" mass="0.4" diaginertia="0.0005 0.0005 0.0005"/>
          <geom name="r_shoulder_visual" class="visual_joint" type="sphere" size="0.055"/>
          <body name="r_shoulder_r_link">
            <joint name="r_shoulder_r" class="shoulder" axis="-1 0 0" range="-0.2 2.6"/>
            <inertial pos="0 0 0" mass="0.3" diaginertia="0.0004 0.0004 0.0004"/>
            <body name="r_upper_arm" gravcomp="1">
              <joint name="r_shoulder_y" class="shoulder" axis="0 0 1" range="-1.4 1.4"/>
              <geom name="r_upper_arm_visual" class="visual" type="capsule" size="0.045" fromto="0 0 -0.03 0 0 -0.27"/>
              <geom name="r_upper_arm_collision" class="collision" type="capsule" size="0.045" fromto="0 0 -0.09 0 0 -0.21"/>
              <body name="r_forearm" pos="0 0 -0.3" gravcomp="1">
                <joint name="r_elbow_p" class="elbow" axis="0 -1 0" range="0 2.5"/>
                <inertial pos="0 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
                <geom name="r_elbow_visual" class="visual_joint" type="sphere" size="0.045"/>
                <site name="r_elbow"/>
                <body name="r_forearm_link" gravcomp="1">
                  <joint name="r_elbow_y" class="elbow" axis="0 0 1" range="-1.5 1.5"/>
                  <geom name="r_forearm_visual" class="visual" type="capsule" size="0.037" fromto="0 0 -0.04 0 0 -0.23"/>
                  <geom name="r_forearm_collision" class="collision" type="capsule" size="0.037" fromto="0 0 -0.07 0 0 -0.22"/>
                  <body name="r_wrist_link" pos="0 0 -0.26" gravcomp="1">
                    <joint name="r_wrist_r" class="wrist" axis="-1 0 0" range="-0.4 0.5"/>
                    <inertial pos="0 0 0" mass="0.1" diaginertia="0.0001 0.0001 0.0001"/>
                    <geom name="r_wrist_visual" class="visual_joint" type="sphere" size="0.03"/>
                    <site name="r_wrist"/>
                    <body name="r_hand" gravcomp="1">
                      <joint name="r_wrist_p" class="wrist" axis="0 -1 0" range="-1.2 1.2"/>
                      <geom name="r_palm_visual" class="visual" type="box" size="0.045 0.016 0.05" pos="0 0 -0.06"/>
                      <geom name="r_fingers_visual" class="visual" type="capsule" size="0.016"
                            fromto="-0.028 0 -0.115 0.028 0 -0.115"/>
                      <geom name="r_thumb_visual" class="visual_joint" type="capsule" size="0.012"
                            fromto="0.04 0 -0.04 0.055 0 -0.085"/>
                      <geom name="r_hand_collision" class="collision" type="box" size="0.045 0.02 0.065" pos="0 0 -0.07"/>
                      <site name="r_hand" pos="0 0 -0.07"/>
                      <site name="r_grip" pos="0 0 -0.08" quat="0 1 0 0"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The shoulder links sit inside the shoulder bar: their neighbours would touch at rest. -->
    <exclude body1="torso" body2="l_upper_arm"/>
    <exclude body1="torso" body2="r_upper_arm"/>
  </contact>

  <actuator>
    <position name="neck_y" joint="neck_y" class="neck"/>
    <position name="neck_p" joint="neck_p" class="neck"/>
    <position name="l_shoulder_p" joint="l_shoulder_p" class="shoulder"/>
    <position name="l_shoulder_r" joint="l_shoulder_r" class="shoulder"/>
    <position name="l_shoulder_y" joint="l_shoulder_y" class="shoulder"/>
    <position name="l_elbow_p" joint="l_elbow_p" class="elbow"/>
    <position name="l_elbow_y" joint="l_elbow_y" class="elbow"/>
    <position name="l_wrist_r" joint="l_wrist_r" class="wrist"/>
    <position name="l_wrist_p" joint="l_wrist_p" class="wrist"/>
    <position name="r_shoulder_p" joint="r_shoulder_p" class="shoulder"/>
    <position name="r_shoulder_r" joint="r_shoulder_r" class="shoulder"/>
    <position name="r_shoulder_y" joint="r_shoulder_y" class="shoulder"/>
    <position name="r_elbow_p" joint="r_elbow_p" class="elbow"/>
    <position name="r_elbow_y" joint="r_elbow_y" class="elbow"/>
    <position name="r_wrist_r" joint="r_wrist_r" class="wrist"/>
    <position name="r_wrist_p" joint="r_wrist_p" class="wrist"/>
  </actuator>

  <keyframe>
    <!-- qpos and ctrl in the joint order neck_y neck_p, l_shoulder_p l_shoulder_r l_shoulder_y
         l_elbow_p l_elbow_y l_wrist_r l_wrist_p, then the same for the right arm. The task
         postures (reach, rake, vacuum) are read by joint name (envs/physics.py), so that a tool
         attached later, whose joints enter qpos in the middle of the tree, cannot shift them. -->
    <!-- Arms relaxed at the sides, elbows slightly bent, looking ahead and down. -->
    <key name="home"
         qpos="0 0.5  0.1 0.1 0 0.3 0 0 0  0.1 0.1 0 0.3 0 0 0"
         ctrl="0 0.5  0.1 0.1 0 0.3 0 0 0  0.1 0.1 0 0.3 0 0 0"/>
    <!-- DIJE/Reach-v0: left arm raised forward and out, elbow bent; the head turned left and
         down so that the wrist and the elbow are both in view. -->
    <key name="reach"
         qpos="0.85 0.5  1.0 0.6 0 0.9 0 0 0  0.1 0.1 0 0.3 0 0 0"
         ctrl="0.85 0.5  1.0 0.6 0 0.9 0 0 0  0.1 0.1 0 0.3 0 0 0"/>
    <!-- DIJE/Rake-v0: right hand before the chest, left arm forward and low. -->
    <key name="rake"
         qpos="0.75 0.8  0.5 0.1 0 0.3 0 0 0  0.5 0.1 0 1.2 0 0 0"
         ctrl="0.75 0.8  0.5 0.1 0 0.3 0 0 0  0.5 0.1 0 1.2 0 0 0"/>
    <!-- DIJE/Vacuum-v0: left arm forward, elbow bent, the cleaner's stick down to the floor. -->
    <key name="vacuum"
         qpos="0.1 0.9  0.55 0.1 0 0.9 0 0 0  0.1 0.1 0 0.3 0 0 0"
         ctrl="0.1 0.9  0.55 0.1 0 0.9 0 0 0  0.1 0.1 0 0.3 0 0 0"/>
  </keyframe>
</mujoco>

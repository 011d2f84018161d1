<!--
  The distractor person: an articulated adult figure (1.75 m) moved kinematically by
  dije_gym.envs.distractor. The root body is a mocap body at the pelvis; limb angles are set
  on hinge joints each frame. Nothing here collides, and gravity compensation keeps the limbs
  where they were put between frames, so the figure never acts on the robot.
  Frames: the person faces +x of its root, +y is its left. Joint signs: *_shoulder_p > 0 raises
  the arm forward, *_shoulder_r > 0 abducts, *_elbow > 0 flexes, *_hip > 0 swings the leg
  forward, *_knee > 0 flexes, waist_p > 0 leans forward.
  A swivel chair (its own mocap body) is used in the seated mode and parked out of view otherwise.
-->
<mujoco model="dije_person">
  <compiler angle="radian" autolimits="true"/>

  <asset>
    <texture name="person_skin" type="cube" file="textures/skin.png"/>
    <texture name="person_shirt" type="cube" file="textures/shirt.png"/>
    <texture name="person_trousers" type="cube" file="textures/trousers.png"/>
    <texture name="person_chair" type="cube" file="textures/chair.png"/>
    <material name="person_skin" texture="person_skin" texuniform="true" texrepeat="8 8"/>
    <material name="person_shirt" texture="person_shirt" texuniform="true" texrepeat="5 5"/>
    <material name="person_trousers" texture="person_trousers" texuniform="true" texrepeat="5 5"/>
    <material name="person_chair" texture="person_chair" texuniform="true" texrepeat="5 5"/>
  </asset>

  <default>
    <default class="person">
      <joint damping="1" limited="false"/>
      <geom contype="0" conaffinity="0" group="1" density="500" material="person_shirt"/>
      <default class="person_skin">
        <geom material="person_skin"/>
      </default>
      <default class="person_trousers">
        <geom material="person_trousers"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="person" mocap="true" pos="-50 0 0.97" childclass="person">
      <geom name="person_pelvis" class="person_trousers" type="capsule" size="0.12" fromto="0 -0.07 0 0 0.07 0"/>
      <body name="person_torso" gravcomp="1">
        <joint name="person_waist_y" axis="0 0 1"/>
        <joint name="person_waist_p" axis="0 1 0"/>
        <joint name="person_waist_r" axis="1 0 0"/>
        <geom name="person_chest" type="box" size="0.11 0.18 0.22" pos="0 0 0.27"/>
        <geom name="person_neck" class="person_skin" type="capsule" size="0.045" fromto="0 0 0.48 0 0 0.56"/>
        <body name="person_head" pos="0 0 0.56" gravcomp="1">
          <joint name="person_neck_y" axis="0 0 1"/>
          <geom name="person_head" class="person_skin" type="sphere" size="0.1" pos="0.01 0 0.1"/>
          <geom name="person_hair" class="person_trousers" type="sphere" size="0.095" pos="-0.02 0 0.13"/>
        </body>
        <body name="person_l_upper_arm" pos="0 0.23 0.44" gravcomp="1">
          <joint name="person_l_shoulder_p" axis="0 -1 0"/>
          <joint name="person_l_shoulder_r" axis="1 0 0"/>
          <geom name="person_l_upper_arm" type="capsule" size="0.05" fromto="0 0 0 0 0 -0.28"/>
          <body name="person_l_forearm" pos="0 0 -0.29" gravcomp="1">
            <joint name="person_l_elbow" axis="0 -1 0"/>
            <geom name="person_l_forearm" class="person_skin" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.24"/>
            <geom name="person_l_hand" class="person_skin" type="box" size="0.025 0.045 0.07" pos="0 0 -0.32"/>
          </body>
        </body>
        <body name="person_r_upper_arm" pos="0 -0.23 0.44" gravcomp="1">
          <joint name="person_r_shoulder_p" axis="0 -1 0"/>
          <joint name="person_r_shoulder_r" axis="-1 0 0"/>
          <geom name="person_r_upper_arm" type="capsule" size="0.05" fromto="0 0 0 0 0 -0.28"/>
          <body name="person_r_forearm" pos="0 0 -0.29" gravcomp="1">
            <joint name="person_r_elbow" axis="0 -1 0"/>
            <geom name="person_r_forearm" class="person_skin" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.24"/>
            <geom name="person_r_hand" class="person_skin" type="box" size="0.025 0.045 0.07" pos="0 0 -0.32"/>
          </body>
        </body>
      </body>
      <body name="person_l_thigh" pos="0 0.1 -0.05" gravcomp="1">
        <joint name="person_l_hip" axis="0 -1 0"/>
        <geom name="person_l_thigh" class="person_trousers" type="capsule" size="0.07" fromto="0 0 0 0 0 -0.42"/>
        <body name="person_l_shin" pos="0 0 -0.44" gravcomp="1">
          <joint name="person_l_knee" axis="0 1 0"/>
          <geom name="person_l_shin" class="person_trousers" type="capsule" size="0.055" fromto="0 0 0 0 0 -0.4"/>
          <geom name="person_l_foot" class="person_trousers" type="box" size="0.12 0.05 0.035" pos="0.06 0 -0.445"/>
        </body>
      </body>
      <body name="person_r_thigh" pos="0 -0.1 -0.05" gravcomp="1">
        <joint name="person_r_hip" axis="0 -1 0"/>
        <geom name="person_r_thigh" class="person_trousers" type="capsule" size="0.07" fromto="0 0 0 0 0 -0.42"/>
        <body name="person_r_shin" pos="0 0 -0.44" gravcomp="1">
          <joint name="person_r_knee" axis="0 1 0"/>
          <geom name="person_r_shin" class="person_trousers" type="capsule" size="0.055" fromto="0 0 0 0 0 -0.4"/>
          <geom name="person_r_foot" class="person_trousers" type="box" size="0.12 0.05 0.035" pos="0.06 0 -0.445"/>
        </body>
      </body>
    </body>

    <body name="person_chair" mocap="true" pos="-50 0 0" childclass="person">
      <geom name="person_chair_seat" type="box" size="0.25 0.25 0.04" pos="0 0 0.43" material="person_chair"/>
      <geom name="person_chair_back" type="box" size="0.03 0.24 0.25" pos="-0.24 0 0.75" material="person_chair"/>
      <geom name="person_chair_post" type="cylinder" size="0.03 0.2" pos="0 0 0.2" material="person_chair"/>
      <geom name="person_chair_foot" type="cylinder" size="0.3 0.02" pos="0 0 0.02" material="person_chair"/>
    </body>
  </worldbody>
</mujoco>

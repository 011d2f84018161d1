<!--
  A stick vacuum cleaner (DIJE/Vacuum-v0). Frame of the body "vacuum": the hand's grip
  frame turned half a turn about x (x towards the thumb, z back along the forearm when the
  arm hangs down). The stick hangs from a passive swivel at the grip (axis y), so gravity
  keeps the head on the floor wherever the hand goes; the head pitches freely on the stick and rides on four wheels that turn about
  its y axis: it rolls forwards and backwards and must slide (friction 1) to move sideways.
-->
<mujoco model="vacuum">
  <compiler angle="radian"/>
  <asset>
    <!-- Speckled, like the robot's shell: flow and template matching need texture. -->
    <texture name="speckle" type="cube" builtin="flat" mark="random" random="0.3" width="64" height="64"
             rgb1="0.15 0.45 0.85" markrgb="0.85 0.9 1"/>
    <material name="body" texture="speckle"/>
  </asset>
  <default>
    <default class="vacuum">
      <joint damping="0.05" armature="0.001"/>
      <geom density="300" contype="0" conaffinity="0" group="2" material="body"/>
      <site group="4" size="0.012" rgba="1 0 0 1"/>
      <default class="wheel">
        <joint axis="0 1 0" damping="0.02" armature="0.0002"/>
        <geom type="sphere" size="0.022" contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001"
              rgba="0.1 0.1 0.1 1" density="500"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="vacuum" childclass="vacuum">
      <joint name="swivel" axis="0 1 0" range="-0.6 1.4" damping="0.05"/>
      <!-- As in rake.xml: the body's frame is the grip frame turned half a turn about x. -->
      <site name="grip" quat="0 1 0 0"/>
      <geom name="handle" type="capsule" size="0.02" fromto="0 0 0.04 0 0 -0.06" rgba="0.2 0.2 0.2 1"/>
      <geom name="stick" type="capsule" size="0.014" fromto="0 0 -0.06 -0.6 -0.35 -1.0"/>
      <body name="vacuum_head" pos="-0.6 -0.35 -1.0" quat="0.8639303 -0.0360133 0.5019023 0.0205324">
        <geom name="head" type="box" size="0.09 0.16 0.04" pos="0.02 0 0.01"/>
        <geom name="nozzle" type="box" size="0.015 0.15 0.015" pos="0.11 0 -0.015" rgba="0.9 0.6 0.1 1"/>
        <site name="tip" pos="0.02 0 0.045"/>
        <body name="wheel_fl" pos="0.08 0.12 -0.03"><joint name="wheel_fl" class="wheel"/><geom name="wheel_fl" class="wheel"/></body>
        <body name="wheel_fr" pos="0.08 -0.12 -0.03"><joint name="wheel_fr" class="wheel"/><geom name="wheel_fr" class="wheel"/></body>
        <body name="wheel_rl" pos="-0.05 0.12 -0.03"><joint name="wheel_rl" class="wheel"/><geom name="wheel_rl" class="wheel"/></body>
        <body name="wheel_rr" pos="-0.05 -0.12 -0.03"><joint name="wheel_rr" class="wheel"/><geom name="wheel_rr" class="wheel"/></body>
      </body>
    </body>
  </worldbody>
</mujoco>

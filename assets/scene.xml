<!--
  The DIJE scene: the humanoid (humanoid.xml) in a room with a textured floor and walls, and the
  distractor person (person.xml) in the background. One camera frame is 1/30 s = 10 physics
  steps of 1/300 s; implicitfast keeps the position actuators' damping stable on light links.
-->
<mujoco model="dije_scene">
  <include file="humanoid.xml"/>
  <include file="person.xml"/>

  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0033333333333333335" integrator="implicitfast"/>
  <statistic center="0.4 0 1.1" extent="2.5"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="60"/>
    <global offwidth="1280" offheight="960"/>
    <!-- Coarse tessellation: vertex work dominates CPU (llvmpipe) rendering. -->
    <quality numslices="10" numstacks="6" numquads="1"/>
  </visual>

  <asset>
    <texture name="floor" type="2d" file="textures/floor.png"/>
    <texture name="wall" type="2d" file="textures/wall.png"/>
    <material name="floor" texture="floor" texrepeat="2 2" texuniform="true"/>
    <material name="wall" texture="wall" texrepeat="1 1" texuniform="true"/>
  </asset>

  <worldbody>
    <light name="ceiling" pos="1 0 3.5" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5"
           castshadow="true"/>
    <geom name="floor" type="plane" size="10 10 1" material="floor" contype="1" conaffinity="1"/>
    <geom name="back_wall" type="plane" size="8 2 1" pos="4 0 2" xyaxes="0 -1 0 0 0 1" material="wall"/>
    <geom name="left_wall" type="plane" size="8 2 1" pos="0 4 2" xyaxes="1 0 0 0 0 1" material="wall"/>
    <geom name="right_wall" type="plane" size="8 2 1" pos="0 -4 2" xyaxes="-1 0 0 0 0 1" material="wall"/>
  </worldbody>
</mujoco>

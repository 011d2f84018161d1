<!--
  A garden rake (DIJE/Rake-v0). Frame of the body "rake": the right hand's grip frame turned half a turn about x. The
  right hand holds the end of the shaft at a pivot (two passive hinges across the shaft: a
  grip that holds the rake but lets it turn, as the paper's soft hand does); the left hand
  holds the shaft further down at the sleeve, which slides freely along it. The task joins
  the sleeve's "hold" site to the left hand's grip with a connect constraint, closing the
  chain; the shaft direction and the sleeve's place are those of the task posture.
-->
<mujoco model="rake">
  <compiler angle="radian"/>
  <asset>
    <texture name="wood" type="cube" builtin="flat" mark="random" random="0.3" width="64" height="64"
             rgb1="0.55 0.35 0.15" markrgb="0.85 0.7 0.45"/>
    <material name="wood" texture="wood"/>
    <texture name="steel" type="cube" builtin="flat" mark="random" random="0.35" width="64" height="64"
             rgb1="0.3 0.32 0.35" markrgb="0.85 0.85 0.9"/>
    <material name="steel" texture="steel"/>
  </asset>
  <default>
    <default class="rake">
      <joint damping="0.05" armature="0.001"/>
      <geom density="150" contype="0" conaffinity="0" group="2" material="wood"/>
      <site group="4" size="0.012" rgba="1 0 0 1"/>
    </default>
  </default>
  <worldbody>
    <body name="rake" childclass="rake">
      <!-- The body's frame is the hand's frame before the grip convention turned z out of the
           fist: the grip site, half a turn about x, lands on the hand's attachment frame. -->
      <site name="grip" quat="0 1 0 0"/>
      <joint name="pivot_a" axis="0.9231 0.3846 -0.0000" range="-0.8 0.8"/>
      <joint name="pivot_b" axis="-0.0971 0.2332 -0.9676" range="-0.8 0.8"/>
      <geom name="shaft" type="capsule" size="0.016" fromto="0 0 0 -0.4279 1.0271 0.2905"/>
      <body name="sleeve" pos="-0.2177 0.5225 0.1478">
        <joint name="slide" type="slide" axis="-0.3721 0.8932 0.2526" range="-0.45 0.45" damping="0.2"/>
        <geom name="sleeve" type="cylinder" size="0.024 0.04" fromto="0.0149 -0.0357 -0.0101 -0.0149 0.0357 0.0101" material="steel"/>
        <site name="hold"/>
      </body>
      <body name="rake_head" pos="-0.4279 1.0271 0.2905" zaxis="0.3721 -0.8932 -0.2526">
        <geom name="crossbar" type="box" size="0.2 0.07 0.03" material="steel"/>
        <site name="tip" pos="0 0 -0.03"/>
        <geom name="tine_0" type="capsule" size="0.008" fromto="-0.180 0 -0.02 -0.180 0.09 -0.06" material="steel"/>
        <geom name="tine_1" type="capsule" size="0.008" fromto="-0.120 0 -0.02 -0.120 0.09 -0.06" material="steel"/>
        <geom name="tine_2" type="capsule" size="0.008" fromto="-0.060 0 -0.02 -0.060 0.09 -0.06" material="steel"/>
        <geom name="tine_3" type="capsule" size="0.008" fromto="0.000 0 -0.02 0.000 0.09 -0.06" material="steel"/>
        <geom name="tine_4" type="capsule" size="0.008" fromto="0.060 0 -0.02 0.060 0.09 -0.06" material="steel"/>
        <geom name="tine_5" type="capsule" size="0.008" fromto="0.120 0 -0.02 0.120 0.09 -0.06" material="steel"/>
        <geom name="tine_6" type="capsule" size="0.008" fromto="0.180 0 -0.02 0.180 0.09 -0.06" material="steel"/>
      </body>
    </body>
  </worldbody>
</mujoco>

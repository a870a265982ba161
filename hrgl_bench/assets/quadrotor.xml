<!--
  hrgl-bench quadrotor: a 1.25 kg X-configuration quadrotor with 0.17 m arms.

  Frames: the body frame is x forward, y left, z up (FLU); the world is x east, y north, z up, so yaw 0 faces
  east and positive yaw turns the nose towards north (counter-clockwise seen from above).

  Rotors, in actuator order (PX4 "quad X" numbering):
    0 thrust_fr  front right  spins CCW seen from above
    1 thrust_rl  rear left    spins CCW
    2 thrust_fl  front left   spins CW
    3 thrust_rr  rear right   spins CW
  Each rotor is a motor on a site: control = thrust in newtons along the site's z axis, ctrlrange 0..9 N,
  giving a thrust-to-weight ratio of 4 * 9 / (1.25 * 9.81) = 2.94. The sixth gear entry is the yaw reaction
  torque per newton of thrust (0.016 m): a rotor spinning CCW pushes the airframe CW, i.e. about -z, so CCW
  rotors carry -0.016 and CW rotors +0.016. Diagonal rotors spin the same way and so share a sign.

  Mass and inertia are set explicitly by <inertial> (the geoms carry no mass) so that they are the documented
  values rather than whatever the visual shapes would imply. Air drag is MuJoCo's inertia-box fluid model,
  switched on by the density/viscosity options: the drag acts on the box with this body's mass and inertia,
  about 0.25 x 0.25 x 0.085 m, i.e. a quadratic drag with Cd = 1 on that box's faces.

  hrgl_bench/envs/quadrotor/vehicle.py (VehicleParams) reads these numbers back and can write changed ones;
  keep the element names below, which it looks up.
-->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" gravity="0 0 -9.81" density="1.225" viscosity="1.8e-05" integrator="implicitfast"/>

  <default>
    <default class="quadrotor">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" mass="0"/>
      </default>
      <default class="collision">
        <geom group="3" mass="0" friction="0.8 0.02 0.001" rgba="0.5 0.5 0.5 0.3"/>
      </default>
      <site group="5" size="0.01"/>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.18 0.19 0.21 1"/>
    <material name="motor" rgba="0.55 0.56 0.6 1"/>
    <material name="prop" rgba="0.85 0.85 0.88 0.35"/>
    <material name="nose" rgba="0.9 0.25 0.15 1"/>
  </asset>

  <worldbody>
    <body name="airframe" pos="0 0 0.1" childclass="quadrotor">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.25" diaginertia="0.007 0.0075 0.013"/>

      <geom name="hub" class="visual" type="box" size="0.07 0.05 0.03" material="frame"/>
      <geom name="nose" class="visual" type="box" size="0.015 0.03 0.012" pos="0.075 0 0.01" material="nose"/>
      <geom name="arm_fr_rl" class="visual" type="box" size="0.17 0.012 0.008" pos="0 0 0.015"
            euler="0 0 -0.7853981633974483" material="frame"/>
      <geom name="arm_fl_rr" class="visual" type="box" size="0.17 0.012 0.008" pos="0 0 0.015"
            euler="0 0 0.7853981633974483" material="frame"/>
      <geom name="motor_fr" class="visual" type="cylinder" size="0.018 0.012" pos="0.1202082 -0.1202082 0.03"
            material="motor"/>
      <geom name="motor_rl" class="visual" type="cylinder" size="0.018 0.012" pos="-0.1202082 0.1202082 0.03"
            material="motor"/>
      <geom name="motor_fl" class="visual" type="cylinder" size="0.018 0.012" pos="0.1202082 0.1202082 0.03"
            material="motor"/>
      <geom name="motor_rr" class="visual" type="cylinder" size="0.018 0.012" pos="-0.1202082 -0.1202082 0.03"
            material="motor"/>
      <geom name="prop_fr" class="visual" type="cylinder" size="0.11 0.003" pos="0.1202082 -0.1202082 0.045"
            material="prop"/>
      <geom name="prop_rl" class="visual" type="cylinder" size="0.11 0.003" pos="-0.1202082 0.1202082 0.045"
            material="prop"/>
      <geom name="prop_fl" class="visual" type="cylinder" size="0.11 0.003" pos="0.1202082 0.1202082 0.045"
            material="prop"/>
      <geom name="prop_rr" class="visual" type="cylinder" size="0.11 0.003" pos="-0.1202082 -0.1202082 0.045"
            material="prop"/>
      <geom name="skid_left" class="visual" type="capsule" size="0.008" fromto="-0.09 0.08 -0.092 0.09 0.08 -0.092"
            material="frame"/>
      <geom name="skid_right" class="visual" type="capsule" size="0.008"
            fromto="-0.09 -0.08 -0.092 0.09 -0.08 -0.092" material="frame"/>

      <!-- Contacts go through three simple shapes only: the hub box and the two skids. -->
      <geom name="hub_collision" class="collision" type="box" size="0.07 0.05 0.03"/>
      <geom name="skid_left_collision" class="collision" type="capsule" size="0.008"
            fromto="-0.09 0.08 -0.092 0.09 0.08 -0.092"/>
      <geom name="skid_right_collision" class="collision" type="capsule" size="0.008"
            fromto="-0.09 -0.08 -0.092 0.09 -0.08 -0.092"/>

      <site name="imu" pos="0 0 0"/>
      <site name="rotor_fr" pos="0.1202082 -0.1202082 0.03"/>
      <site name="rotor_rl" pos="-0.1202082 0.1202082 0.03"/>
      <site name="rotor_fl" pos="0.1202082 0.1202082 0.03"/>
      <site name="rotor_rr" pos="-0.1202082 -0.1202082 0.03"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="thrust_fr" class="quadrotor" site="rotor_fr" gear="0 0 1 0 0 -0.016" ctrlrange="0 9"/>
    <motor name="thrust_rl" class="quadrotor" site="rotor_rl" gear="0 0 1 0 0 -0.016" ctrlrange="0 9"/>
    <motor name="thrust_fl" class="quadrotor" site="rotor_fl" gear="0 0 1 0 0 0.016" ctrlrange="0 9"/>
    <motor name="thrust_rr" class="quadrotor" site="rotor_rr" gear="0 0 1 0 0 0.016" ctrlrange="0 9"/>
  </actuator>

  <!-- Whether any of the airframe's geoms touches anything: read by the env's compiled flight loop after every
       control tick, which cannot see mjData's contact count. -->
  <sensor>
    <contact name="airframe_contact" body1="airframe" num="1" data="found"/>
  </sensor>
</mujoco>

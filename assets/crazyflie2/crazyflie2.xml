<!--
  Bitcraze Crazyflie 2.x nano quadrotor, built from published parameters (README.md gives every
  number and its source), in the layout of ../quadrotor/hummingbird.xml.

  One rigid body, no joint (mjquad's fleet attaches it and adds the free joint; scene.xml flies a
  standalone copy). X configuration: motors M1 front-right, M2 back-right, M3 back-left,
  M4 front-left, as Bitcraze numbers them; body x points forward between M1 and M4.

  Two actuator sets, as in hummingbird.xml (a fleet keeps one, fleet.actuation):
  - body wrench (ctrl 0-3): thrust and body torques on the imu site, ranges = the box the rotor
    limit implies;
  - rotors (ctrl 4-7): one actuator per motor at its rotor site, thrust f [N] along the rotor axis
    and the reaction torque +-k_M f, limited to [0, f_max], with a first-order motor lag.
-->
<mujoco model="crazyflie2">
  <compiler angle="radian" autolimits="true"/>

  <!-- g = 9.8 and RK4 at 1 kHz, as for the Hummingbird (the thesis's physics). -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/>

  <default>
    <default class="crazyflie2">
      <motor ctrllimited="true"/>
      <!-- Rotors: ctrl = commanded thrust [N]; act' = (ctrl - act) / tau (README: why "filter"). -->
      <general ctrllimited="true" dyntype="filter" dynprm="0.05"/>
      <site group="5"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" mass="0"/>
      </default>
      <default class="collision">
        <!-- The same contact bits as the Hummingbird (its README, "Contacts"). -->
        <geom group="3" contype="2" conaffinity="0" mass="0" rgba="0.5 0.5 0.5 0.3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="hull" rgba="0.20 0.22 0.25 1"/>
    <material name="arm" rgba="0.85 0.85 0.85 1"/>
    <material name="rotor" rgba="0.15 0.35 0.80 0.6"/>
    <material name="rotor_front" rgba="0.85 0.15 0.10 0.6"/>
  </asset>

  <worldbody>
    <body name="crazyflie2" childclass="crazyflie2">
      <!-- m = 0.027 kg, I = diag(1.4e-5, 1.4e-5, 2.17e-5) kg m^2 about the centre of mass at the
           body origin (README). -->
      <inertial pos="0 0 0" mass="0.027" diaginertia="1.4e-5 1.4e-5 2.17e-5"/>
      <site name="imu" pos="0 0 0"/>
      <!-- Rotor hubs: 0.046 m from the centre on the diagonals (92 mm motor to motor), 0.0325 m
           along x and y; each site's z axis is its rotor axis. -->
      <site name="m1" pos="0.0325269 -0.0325269 0.01"/>
      <site name="m2" pos="-0.0325269 -0.0325269 0.01"/>
      <site name="m3" pos="-0.0325269 0.0325269 0.01"/>
      <site name="m4" pos="0.0325269 0.0325269 0.01"/>

      <geom name="hull" class="visual" type="box" size="0.015 0.012 0.004" material="hull"/>
      <geom name="arm_13" class="visual" type="box" size="0.046 0.003 0.002" euler="0 0 -0.785398" material="arm"/>
      <geom name="arm_24" class="visual" type="box" size="0.046 0.003 0.002" euler="0 0 0.785398" material="arm"/>
      <geom name="rotor_m1" class="visual" type="cylinder" size="0.0225 0.0005" pos="0.0325269 -0.0325269 0.01" material="rotor_front"/>
      <geom name="rotor_m2" class="visual" type="cylinder" size="0.0225 0.0005" pos="-0.0325269 -0.0325269 0.01" material="rotor"/>
      <geom name="rotor_m3" class="visual" type="cylinder" size="0.0225 0.0005" pos="-0.0325269 0.0325269 0.01" material="rotor"/>
      <geom name="rotor_m4" class="visual" type="cylinder" size="0.0225 0.0005" pos="0.0325269 0.0325269 0.01" material="rotor_front"/>

      <!-- Collision: the board and battery (0.03 x 0.024 x 0.02 m) and a disc over the rotors
           (radius 0.046 + 0.0225 = 0.0685 m). -->
      <geom name="hull_collision" class="collision" type="box" size="0.015 0.012 0.01"/>
      <geom name="rotor_disc_collision" class="collision" type="cylinder" size="0.0685 0.003" pos="0 0 0.01"/>
    </body>
  </worldbody>

  <!-- Body-wrench set, with f_max = 0.1488375 N, d = 0.0325269 m, k_M = 0.005964552 m:
       thrust 0..4 f_max; roll, pitch +-2 d f_max (two rotors of a side full, the others off);
       yaw +-2 k_M f_max. -->
  <actuator>
    <motor class="crazyflie2" name="thrust" site="imu" gear="0 0 1 0 0 0" ctrlrange="0 0.59535"/>
    <motor class="crazyflie2" name="roll" site="imu" gear="0 0 0 1 0 0" ctrlrange="-0.00968249 0.00968249"/>
    <motor class="crazyflie2" name="pitch" site="imu" gear="0 0 0 0 1 0" ctrlrange="-0.00968249 0.00968249"/>
    <motor class="crazyflie2" name="yaw" site="imu" gear="0 0 0 0 0 1" ctrlrange="-0.00177550 0.00177550"/>
    <!-- Rotors: M1 and M3 spin counter-clockwise seen from above (reaction torque -z), M2 and M4
         clockwise (+z); the alternation is what the mixer needs. -->
    <general class="crazyflie2" name="m1" site="m1" gear="0 0 1 0 0 -0.005964552" ctrlrange="0 0.1488375"/>
    <general class="crazyflie2" name="m2" site="m2" gear="0 0 1 0 0 0.005964552" ctrlrange="0 0.1488375"/>
    <general class="crazyflie2" name="m3" site="m3" gear="0 0 1 0 0 -0.005964552" ctrlrange="0 0.1488375"/>
    <general class="crazyflie2" name="m4" site="m4" gear="0 0 1 0 0 0.005964552" ctrlrange="0 0.1488375"/>
  </actuator>

  <!-- Hover: thrust = m g = 0.027 x 9.8 = 0.2646 N, no torque, rotors idle. -->
  <keyframe>
    <key name="hover" ctrl="0.2646 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>

<!--
  AscTec Hummingbird quadrotor, parameterised as in the RotorS simulator
  (rotors_description/urdf/hummingbird.xacro); see README.md for every number and its source.

  One rigid body, no joint: mjquad's fleet (mjquad/fleet.py) attaches this model with
  dm_control.mjcf and adds the free joint on the attachment frame (a free joint inside an attached
  body does not compile there). For a standalone, flying vehicle load scene.xml, which attaches
  this body under a body that carries the free joint.

  Two actuator sets (README.md, "Actuators"); a fleet keeps one of them (fleet.actuation):
  - body wrench (ctrl 0-3, the thesis presets): thrust and body torques on the imu site, the
    thesis's control inputs T and tau_B directly; their ctrl ranges are the box that the rotor
    limit implies;
  - rotors (ctrl 4-7): one actuator per rotor at its rotor site, thrust f [N] along the rotor axis
    and the reaction torque +-c_M f about it (the sign is the spin direction), limited to
    [0, f_max], with a first-order motor lag (dynprm = the spin-up time constant).
  Loaded standalone, both sets act (their forces add); the hover keyframe drives the wrench set.
-->
<mujoco model="hummingbird">
  <compiler angle="radian" autolimits="true"/>

  <!-- g = 9.8, not 9.81: the thesis (and its MATLAB model) uses 9.8, and the hover thrust m g is
       compared with it. RK4 at 1 kHz is the thesis's fixed-step physics rate. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/>

  <default>
    <default class="hummingbird">
      <!-- Thrust 0..4 kT w_max^2; roll/pitch +-arm kT w_max^2; yaw +-c_M 2 kT w_max^2 (README). -->
      <motor ctrllimited="true"/>
      <!-- Rotor actuators: gain 1 (ctrl = commanded rotor thrust [N]), a first-order lag on it
           (dyntype filter: act' = (ctrl - act) / tau, integrated by RK4 exactly like the state;
           MuJoCo's filterexact is exact only under Euler/implicit, see README.md). -->
      <general ctrllimited="true" dyntype="filter" dynprm="0.0125"/>
      <site group="5"/>
      <default class="visual">
        <!-- Visual only: no contacts, no mass (the explicit inertial below is the vehicle). -->
        <geom group="2" contype="0" conaffinity="0" mass="0"/>
      </default>
      <default class="collision">
        <!-- Bit 2 (value 2) = "vehicle"; conaffinity 0 so vehicles ignore each other and only
             geoms with conaffinity bit 2 (the floor) collide with them. fleet.py sets
             conaffinity="2" when vehicle-vehicle contacts are asked for. -->
        <geom group="3" contype="2" conaffinity="0" mass="0" rgba="0.5 0.5 0.5 0.3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="hull" rgba="0.20 0.22 0.25 1"/>
    <material name="arm" rgba="0.10 0.10 0.10 1"/>
    <material name="rotor" rgba="0.15 0.35 0.80 0.6"/>
    <material name="rotor_front" rgba="0.85 0.15 0.10 0.6"/>
  </asset>

  <worldbody>
    <body name="hummingbird" childclass="hummingbird">
      <!-- Exact parameters whatever the geoms: m = 0.716 kg (0.68 body + 4 x 0.009 rotors),
           I = diag(0.007, 0.007, 0.012) kg m^2 about the centre of mass at the body origin. -->
      <inertial pos="0 0 0" mass="0.716" diaginertia="0.007 0.007 0.012"/>
      <site name="imu" pos="0 0 0"/>
      <!-- Rotor sites: the rotor hubs (RotorS arm_length 0.17 m, rotor_offset_top 0.01 m); each
           site's z axis is its rotor axis (= body z), along which its actuator pushes. -->
      <site name="rotor_front" pos="0.17 0 0.01"/>
      <site name="rotor_left" pos="0 0.17 0.01"/>
      <site name="rotor_back" pos="-0.17 0 0.01"/>
      <site name="rotor_right" pos="0 -0.17 0.01"/>

      <!-- Plus configuration: rotors on +x (front), +y (left), -x (back), -y (right). -->
      <geom name="hull" class="visual" type="box" size="0.05 0.05 0.03" material="hull"/>
      <geom name="arm_x" class="visual" type="box" size="0.17 0.008 0.005" material="arm"/>
      <geom name="arm_y" class="visual" type="box" size="0.008 0.17 0.005" material="arm"/>
      <geom name="rotor_front" class="visual" type="cylinder" size="0.1 0.0015" pos="0.17 0 0.01" material="rotor_front"/>
      <geom name="rotor_left" class="visual" type="cylinder" size="0.1 0.0015" pos="0 0.17 0.01" material="rotor"/>
      <geom name="rotor_back" class="visual" type="cylinder" size="0.1 0.0015" pos="-0.17 0 0.01" material="rotor"/>
      <geom name="rotor_right" class="visual" type="cylinder" size="0.1 0.0015" pos="0 -0.17 0.01" material="rotor"/>

      <!-- Collision hull: the RotorS body box (0.1 x 0.1 x 0.12 m) and a disc that covers the
           four rotors (radius arm + rotor radius = 0.27 m). -->
      <geom name="hull_collision" class="collision" type="box" size="0.05 0.05 0.06"/>
      <geom name="rotor_disc_collision" class="collision" type="cylinder" size="0.27 0.005" pos="0 0 0.01"/>
    </body>
  </worldbody>

  <!-- Site motors on the imu site: the gear is in the site (= body) frame, so ctrl is
       [T (N) along body z, tau_x, tau_y, tau_z (N m) about body axes]. -->
  <actuator>
    <motor class="hummingbird" name="thrust" site="imu" gear="0 0 1 0 0 0" ctrlrange="0 24.0128"/>
    <motor class="hummingbird" name="roll" site="imu" gear="0 0 0 1 0 0" ctrlrange="-1.02054 1.02054"/>
    <motor class="hummingbird" name="pitch" site="imu" gear="0 0 0 0 1 0" ctrlrange="-1.02054 1.02054"/>
    <motor class="hummingbird" name="yaw" site="imu" gear="0 0 0 0 0 1" ctrlrange="-0.192102 0.192102"/>
    <!-- Rotors: f_max = k_T w_max^2 = 6.00319 N; gear[5] = +-c_M = +-0.016 m: the front and back
         rotors spin clockwise seen from above (RotorS direction="cw"), so their drag torque on the
         body is +z; left and right spin counter-clockwise (-z). Spin-up time constant 0.0125 s. -->
    <general class="hummingbird" name="rotor_front" site="rotor_front" gear="0 0 1 0 0 0.016" ctrlrange="0 6.00319"/>
    <general class="hummingbird" name="rotor_left" site="rotor_left" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.00319"/>
    <general class="hummingbird" name="rotor_back" site="rotor_back" gear="0 0 1 0 0 0.016" ctrlrange="0 6.00319"/>
    <general class="hummingbird" name="rotor_right" site="rotor_right" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.00319"/>
  </actuator>

  <!-- Figures MuJoCo's actuators cannot hold: the spin-down time constant [s] (RotorS
       time_constant_down; the actuators' dynprm is the spin-up one, time_constant_up). -->
  <custom>
    <numeric name="motor_tau_down" data="0.025"/>
  </custom>

  <sensor>
    <gyro name="body_gyro" site="imu"/>
    <accelerometer name="body_linacc" site="imu"/>
    <framequat name="body_quat" objtype="site" objname="imu"/>
  </sensor>

  <!-- Hover: thrust = m g = 0.716 x 9.8 = 7.0168 N, no torque, rotors idle. No qpos: this file has
       no joint (scene.xml's hover keyframe adds the pose). -->
  <keyframe>
    <key name="hover" ctrl="7.0168 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>

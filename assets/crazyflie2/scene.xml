<!--
  The Crazyflie's workspace, the thesis's at one tenth of its size: floor 1 m below the origin,
  lights, skybox, cameras, and one free-flying Crazyflie (as ../quadrotor/scene.xml; mjquad's
  fleet drops the standalone vehicle and attaches N of them).
-->
<mujoco model="crazyflie2 scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/>

  <statistic center="0 0 0.4" extent="1.4"/>

  <visual>
    <global offwidth="1920" offheight="1080" azimuth="-130" elevation="-25"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <map znear="0.001" zfar="20"/>
  </visual>

  <asset>
    <!-- menagerie's gradient sky at 32 texels a face, not 512: it renders within one colour level of it
         (measured), and every run copies its model, whose 4.7 MB sky cost about 4 ms of each run's setup -->
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="32" height="192"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="10 10" reflectance="0.2"/>
    <model name="crazyflie2" file="crazyflie2.xml"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <light name="spot" pos="-1.2 -1.2 2" dir="1 1 -1.2" diffuse="0.4 0.4 0.4"/>
    <!-- Floor contype 1 / conaffinity 2, as in the Hummingbird's scene. -->
    <geom name="floor" type="plane" pos="0 0 -1" size="0 0 0.05" material="groundplane"
          contype="1" conaffinity="2"/>
    <!-- Fixed camera over x, y in [-1, 1], z in [0, 1], aimed at (0, 0, 0.4). -->
    <camera name="workspace" pos="-2.4 -2.4 1.6" xyaxes="1 -1 0 1 1 4" fovy="45"/>
    <body name="vehicle">
      <freejoint name="vehicle"/>
      <camera name="track" pos="-0.15 -0.15 0.1" xyaxes="1 -1 0 0.3 0.3 0.9" mode="trackcom"/>
      <attach model="crazyflie2" body="crazyflie2" prefix="vehicle/"/>
    </body>
  </worldbody>

  <keyframe>
    <key name="hover" qpos="0 0 0 1 0 0 0" ctrl="0.2646 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>

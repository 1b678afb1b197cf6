<!--
  The thesis workspace: floor 2 m below the thesis origin, lights, skybox, cameras, and one
  free-flying Hummingbird (standalone use: open this file in the MuJoCo viewer, or MjModel.from_xml_path).

  hummingbird.xml has no joint (see its header), so this scene attaches its body under `vehicle`,
  which carries the free joint, with MuJoCo's own <attach>. mjquad/fleet.py reuses this arena:
  it drops the standalone vehicle (the <model> asset, the `vehicle` body and the keyframe) and
  attaches N vehicles with dm_control.mjcf instead.
-->
<mujoco model="hummingbird scene">
  <compiler angle="radian" autolimits="true"/>
  <!-- Same as hummingbird.xml (an attached model's <option> is not used): g = 9.8 as in the thesis. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/>

  <statistic center="0 0 4" extent="14"/>

  <visual>
    <!-- Off-screen buffer large enough for 1280x720 (and 1920x1080) renders. -->
    <global offwidth="1920" offheight="1080" azimuth="-130" elevation="-25"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <map zfar="200"/>
  </visual>

  <asset>
    <!-- menagerie's gradient sky at 32 texels a face, not 512: it renders within one colour level of it
         (measured), and every run copies its model, whose 4.7 MB sky cost about 4 ms of each run's setup -->
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="32" height="192"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="1 1" reflectance="0.2"/>
    <model name="hummingbird" file="hummingbird.xml"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <light name="spot" pos="-12 -12 20" dir="1 1 -1.2" diffuse="0.4 0.4 0.4"/>
    <!-- Thesis origin is 2 m above the floor. Floor contype 1 / conaffinity 2: it collides with
         the vehicle collision geoms (contype 2) and nothing else (README, "Contacts"). -->
    <geom name="floor" type="plane" pos="0 0 -2" size="0 0 0.05" material="groundplane"
          contype="1" conaffinity="2"/>
    <!-- Fixed camera over the thesis workspace (x, y in [-10, 10], z in [0, 10]), aimed at (0, 0, 4);
         the whole box fits a 16:9 frame with about 15% margin (tests/test_asset.py). -->
    <camera name="workspace" pos="-24 -24 16" xyaxes="1 -1 0 1 1 4" fovy="45"/>
    <body name="vehicle">
      <freejoint name="vehicle"/>
      <!-- Follows the vehicle (world-aligned, translation only). -->
      <camera name="track" pos="-1.5 -1.5 1.0" xyaxes="1 -1 0 0.3 0.3 0.9" mode="trackcom"/>
      <attach model="hummingbird" body="hummingbird" prefix="vehicle/"/>
    </body>
  </worldbody>

  <keyframe>
    <key name="hover" qpos="0 0 0 1 0 0 0" ctrl="7.0168 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>

<!-- drlr open-drawer scene: a cabinet with a prismatic top drawer and a handle.
     Geometry follows IsaacGymEnvs' sektion cabinet (FrankaCabinet): cabinet origin 0.4 m above the
     floor, top drawer joint at (0.0515, 0, 0.3172) in the cabinet frame, sliding 0..0.4 m along +x,
     handle bar (0.014 x 0.15 x 0.02 m) centred 0.305 m in front of the drawer frame, at the height
     of the original's drawer grasp point (0.3, 0.01, 0).
     The Franka Panda is attached at run time (drlr.envs.open_drawer_model) at (1, 0, 0), facing -x.
     Collision groups (IsaacGym filters -> MuJoCo bits): scene geoms contype=2 conaffinity=1, robot
     geoms contype=1 conaffinity=2, so robot-scene pairs collide while robot-robot and
     scene-scene pairs (drawer against carcass) never do. -->
<mujoco model="open_drawer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0016666666666666668" integrator="implicitfast"/>
  <visual>
    <!-- no shadows, no multisampling, coarse capsules (the finger pads): cheap offscreen frames -->
    <quality shadowsize="0" offsamples="0" numslices="8" numstacks="4"/>
    <global offwidth="84" offheight="84"/>
  </visual>

  <default>
    <default class="scene">
      <geom contype="2" conaffinity="1" group="1" friction="1 0.005 0.0001"/>
      <default class="carcass">
        <geom type="box" rgba="0.85 0.85 0.85 1"/>
      </default>
      <default class="drawer">
        <geom type="box" rgba="0.4 0.4 0.4 1" mass="0.2"/>
      </default>
      <default class="handle">
        <geom type="box" rgba="0.6 0.6 0.6 1" mass="0.05" friction="2 0.005 0.0001"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .15 .2"
             width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="4 4" texuniform="true"/>
  </asset>

  <worldbody>
    <light name="key" directional="true" diffuse=".8 .8 .8" specular=".2 .2 .2" pos="1 1 3"
           dir="-1 -1 -3" castshadow="false"/>
    <light name="fill" directional="true" diffuse=".5 .5 .5" specular="0 0 0" pos="2 -1 3"
           dir="-2 1 -3" castshadow="false"/>
    <geom name="floor" class="scene" type="plane" size="3 3 0.1" material="floor"/>

    <body name="cabinet" pos="0 0 0.4">
      <!-- carcass: x in [-0.30, 0.29], y in [-0.40, 0.40], z in [-0.40, 0.40] (cabinet frame) -->
      <geom name="carcass_top" class="carcass" pos="-0.005 0 0.39" size="0.295 0.40 0.01"/>
      <geom name="carcass_bottom" class="carcass" pos="-0.005 0 -0.39" size="0.295 0.40 0.01"/>
      <geom name="carcass_left" class="carcass" pos="-0.005 0.39 0" size="0.295 0.01 0.38"/>
      <geom name="carcass_right" class="carcass" pos="-0.005 -0.39 0" size="0.295 0.01 0.38"/>
      <geom name="carcass_back" class="carcass" pos="-0.29 0 0" size="0.01 0.38 0.38"/>
      <geom name="carcass_shelf" class="carcass" pos="-0.005 0 0.225" size="0.285 0.38 0.01"/>
      <geom name="carcass_doors" class="carcass" pos="0.28 0 -0.08" size="0.01 0.38 0.295"
            rgba="0.75 0.75 0.75 1"/>

      <body name="drawer_top" pos="0.0515 0 0.3172">
        <joint name="drawer_top_joint" type="slide" axis="1 0 0" range="0 0.4" damping="10"
               armature="0.005"/>
        <!-- front plate (face at x = 0.26, drawer frame) and the box behind it -->
        <geom name="drawer_front" class="drawer" pos="0.25 0 0" size="0.01 0.385 0.06"/>
        <geom name="drawer_floor" class="drawer" pos="-0.015 0 -0.055" size="0.255 0.36 0.005"/>
        <geom name="drawer_left" class="drawer" pos="-0.015 0.355 -0.01" size="0.255 0.005 0.05"/>
        <geom name="drawer_right" class="drawer" pos="-0.015 -0.355 -0.01" size="0.255 0.005 0.05"/>
        <geom name="drawer_back" class="drawer" pos="-0.265 0 -0.01" size="0.005 0.35 0.05"/>
        <!-- handle: bar along y, two standoffs to the front plate -->
        <geom name="handle_bar" class="handle" pos="0.305 0 0" size="0.007 0.075 0.01"/>
        <geom name="handle_post_left" class="handle" pos="0.279 0.065 0" size="0.019 0.006 0.006"/>
        <geom name="handle_post_right" class="handle" pos="0.279 -0.065 0" size="0.019 0.006 0.006"/>
        <!-- the original's drawer grasp point: (0.3, 0.01, 0) in the drawer frame -->
        <site name="drawer_grasp" pos="0.3 0.01 0" size="0.005" rgba="1 0 0 1" group="4"/>
      </body>
    </body>
  </worldbody>
</mujoco>

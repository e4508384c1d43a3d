<!--
  Serve scene: the robot (badminton_robot.xml), the court with its floor and net (court.xml,
  placed relative to the robot), the drop mechanism above the hit point and the shuttle
  (Figure 3 of the paper). Derivations and sources: assets/README.md.
  The shuttle's aerodynamics are a passive force at its centre of pressure applied by
  twin/aero.py, so MuJoCo's fluid model is off (density 0).
-->
<mujoco model="badminton_serve">
  <include file="badminton_robot.xml"/>

  <!-- 1 ms step, Euler; contacts of the shuttle are integrated at 0.1 ms by the twin [README 8]. -->
  <option timestep="0.001" integrator="Euler" density="0" viscosity="0" cone="elliptic"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <!-- Truncated cone of the feather skirt: 16 feathers, base 22 mm, tip circle 64 mm [BWF Law 2; README 1]. -->
    <mesh name="shuttle_skirt" vertex="
      0.01100 0.00000 -0.004  0.01016 0.00421 -0.004  0.00778 0.00778 -0.004  0.00421 0.01016 -0.004
      0.00000 0.01100 -0.004  -0.00421 0.01016 -0.004  -0.00778 0.00778 -0.004  -0.01016 0.00421 -0.004
      -0.01100 0.00000 -0.004  -0.01016 -0.00421 -0.004  -0.00778 -0.00778 -0.004  -0.00421 -0.01016 -0.004
      0.00000 -0.01100 -0.004  0.00421 -0.01016 -0.004  0.00778 -0.00778 -0.004  0.01016 -0.00421 -0.004
      0.03200 0.00000 0.061  0.02956 0.01225 0.061  0.02263 0.02263 0.061  0.01225 0.02956 0.061
      0.00000 0.03200 0.061  -0.01225 0.02956 0.061  -0.02263 0.02263 0.061  -0.02956 0.01225 0.061
      -0.03200 0.00000 0.061  -0.02956 -0.01225 0.061  -0.02263 -0.02263 0.061  -0.01225 -0.02956 0.061
      0.00000 -0.03200 0.061  0.01225 -0.02956 0.061  0.02263 -0.02263 0.061  0.02956 -0.01225 0.061"/>
  </asset>

  <default>
    <default class="fixture">
      <geom contype="0" conaffinity="0" group="2" rgba="0.8 0.6 0.1 1"/>
    </default>
    <default class="shuttle">
      <default class="shuttle_visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="shuttle_collision">
        <geom contype="0" conaffinity="0" group="3" rgba="0.9 0.3 0.3 0.3"/>
      </default>
    </default>
    <default class="cork_contact">
      <!-- Cork on strings: ~1 ms, restitution ~0.55, friction 0.4 [Cohen 2015; README 7]. -->
      <pair condim="3" friction="0.4 0.4 0.005 0.0001 0.0001" solref="0.00167 0.187"
            solimp="0.95 0.99 0.001"/>
    </default>
    <default class="feather_contact">
      <!-- Feathers on strings: soft and critically damped, friction 0.3 [design; README 7]. -->
      <pair condim="3" friction="0.3 0.3 0.005 0.0001 0.0001" solref="0.004 1" solimp="0.9 0.95 0.002"/>
    </default>
    <default class="court_floor">
      <!-- Collides only through the explicit pairs below; group 0 like MuJoCo's ground planes. -->
      <geom contype="0" conaffinity="0" group="0" rgba="0.25 0.45 0.35 1"/>
    </default>
    <default class="court_net_collision">
      <geom type="box" contype="0" conaffinity="0" group="3" rgba="0.9 0.3 0.3 0.3"/>
    </default>
    <default class="court">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="court_line">
        <geom type="box" rgba="0.95 0.95 0.95 1"/>
      </default>
      <default class="court_post">
        <geom type="cylinder" rgba="0.3 0.3 0.3 1"/>
      </default>
      <default class="court_net">
        <geom type="box" rgba="0.9 0.9 0.9 0.35"/>
      </default>
    </default>
    <default class="net_contact">
      <!-- Net on shuttle: soft and critically damped, friction 0.5 [design]. -->
      <pair condim="3" friction="0.5 0.5 0.005 0.0001 0.0001" solref="0.01 1"/>
    </default>
    <default class="floor_contact">
      <pair condim="3" friction="0.8 0.8 0.005 0.0001 0.0001" solref="0.01 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 -1 4" dir="0 0.3 -1" directional="true"/>
    <!-- Cameras (twin/render.py): "side" views the swing, "shuttle_fall" looks down the fall [design]. -->
    <camera name="side" pos="1.0 -1.47 2.1" xyaxes="0.926 0.378 0 -0.134 0.327 0.935" fovy="45"/>
    <camera name="shuttle_fall" pos="0.60 -0.22 2.7" xyaxes="0.993 0 -0.115 0.016 0.990 0.138" fovy="45"/>
    <!-- Robot placement: the court seen from the robot, which stands in the right service
         court 0.6 m behind the short service line, turned 25 deg so that it serves diagonally
         (twin/court.py DEFAULT_PLACEMENT: base at court (1.25, -2.60), yaw 25 deg) [README 12]. -->
    <frame name="court" pos="-0.0340773 2.8846731 0" euler="0 0 -0.4363323">
      <include file="court.xml"/>
    </frame>

    <!-- Drop mechanism: the cork centre is released 1.0 m above its place at the hit [paper Fig. 3; README 10]. -->
    <body name="drop_mechanism" pos="0.54 0.0145 2.2828">
      <geom name="drop_clamp" class="fixture" type="box" size="0.04 0.04 0.02"/>
      <site name="release_point" pos="0 0 -0.12" size="0.005"/>
    </body>

    <!-- Shuttle 5.0 g; frame at the CoM, +z towards the skirt, cork down [BWF Law 2; Cohen 2015; README 1]. -->
    <body name="shuttle" pos="0.54 0.0145 2.1628" childclass="shuttle">
      <freejoint name="shuttle_free"/>
      <inertial pos="0 0 0" mass="0.0050" diaginertia="3.0e-6 3.0e-6 1.5e-6"/>
      <geom name="shuttle_cork" class="shuttle_collision" type="sphere" size="0.013" pos="0 0 -0.016"/>
      <geom name="shuttle_skirt" class="shuttle_collision" type="mesh" mesh="shuttle_skirt"/>
      <geom name="shuttle_cork_visual" class="shuttle_visual" type="sphere" size="0.013" pos="0 0 -0.016"
            rgba="0.95 0.95 0.9 1"/>
      <geom name="shuttle_skirt_visual" class="shuttle_visual" type="mesh" mesh="shuttle_skirt"
            rgba="1 1 1 0.5"/>
      <site name="shuttle_centre" pos="0 0 0" size="0.004"/>
      <site name="shuttle_cork" pos="0 0 -0.016" size="0.004"/>
      <site name="shuttle_pressure" pos="0 0 0.030" size="0.003"/>
    </body>
  </worldbody>

  <contact>
    <!-- The only collisions: explicit pairs (no broad phase) [README 9]. -->
    <pair name="strings_cork" class="cork_contact" geom1="string_bed" geom2="shuttle_cork"/>
    <pair name="strings_skirt" class="feather_contact" geom1="string_bed" geom2="shuttle_skirt"/>
    <pair name="floor_cork" class="floor_contact" geom1="floor" geom2="shuttle_cork"/>
    <pair name="floor_skirt" class="floor_contact" geom1="floor" geom2="shuttle_skirt"/>
    <pair name="net_left_cork" class="net_contact" geom1="net_left" geom2="shuttle_cork"/>
    <pair name="net_left_skirt" class="net_contact" geom1="net_left" geom2="shuttle_skirt"/>
    <pair name="net_right_cork" class="net_contact" geom1="net_right" geom2="shuttle_cork"/>
    <pair name="net_right_skirt" class="net_contact" geom1="net_right" geom2="shuttle_skirt"/>
  </contact>

  <equality>
    <!-- The drop mechanism holds the shuttle until release. -->
    <weld name="shuttle_hold" body1="shuttle" body2="drop_mechanism"/>
  </equality>

  <sensor>
    <!-- Racket-shuttle contact: found, and the deepest point (world). -->
    <contact name="racket_shuttle_contact" body1="racket_head" body2="shuttle" data="found pos"
             reduce="mindist" num="1"/>
  </sensor>

  <keyframe>
    <!-- qpos: rail, roll, hit, racket_flex, shuttle (x y z qw qx qy qz); ctrl: rail, roll, hit. -->
    <key name="serve_ready" qpos="0 0 -0.7853982 0 0.54 0.0145 2.1628 1 0 0 0" ctrl="0 0 0"/>
    <key name="hit_pose" qpos="0 0 0 0 0.54 0.0145 2.1628 1 0 0 0" ctrl="0 0 0"/>
  </keyframe>
</mujoco>

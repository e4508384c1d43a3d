<!--
  Serve scene: the badminton robot (badminton_robot.xml), the floor, the drop
  mechanism above the hit point and the shuttle (Figure 3 of the paper).
  Physical values carry their source as in badminton_robot.xml.
-->
<mujoco model="badminton_serve">
  <include file="badminton_robot.xml"/>

  <!-- 1 ms physics step: 100 steps per period of the 10 Hz racket mode, and a falling
       shuttle (about 4 m/s) moves 4 mm per step against a 6 mm string bed [design].
       Air at 20 C: density 1.204 kg/m^3 [ISA]; viscosity 0, as at Reynolds numbers of
       about 1e4 drag is quadratic (the shuttle's drag coefficient below).
       Euler integration (MuJoCo's Euler is implicit in joint damping): the fluid force
       derivatives of implicitfast cost 4 us a step (measured, 2.5x the step), and the
       explicit forces, the shuttle's drag, the racket's throat spring (omega dt = 0.06)
       and the rail and roll servos (omega dt = 0.02), are far from the stability
       limit [design]. -->
  <option timestep="0.001" integrator="Euler" density="1.204" viscosity="0"
          cone="elliptic"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <default>
    <default class="shuttle">
      <!-- The shuttle collides only through the explicit pairs below, which carry their
           own contact parameters (a pair ignores its geoms' solref and friction). -->
      <geom contype="0" conaffinity="0" group="0"/>
    </default>
    <default class="strings_contact">
      <!-- Strings against the shuttle: stiff (4 ms time constant, the 2 dt floor of a
           1 ms step is 2 ms) and lightly damped (ratio 0.3), so the string bed returns
           the shuttle instead of swallowing it; friction 0.5 (feathers and cork on
           nylon strings) [design]. -->
      <pair condim="3" friction="0.5 0.5 0.005 0.0001 0.0001" solref="0.004 0.3"
            solimp="0.95 0.99 0.001"/>
    </default>
    <default class="floor_contact">
      <pair condim="3" friction="0.8 0.8 0.005 0.0001 0.0001" solref="0.01 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 -1 4" dir="0 0.3 -1" directional="true"/>

    <!-- Cameras for render_mode="rgb_array"/"human" and `badminton serve --video`
         (twin/render.py): "side", an elevated view of the swing (the hit axis is vertical,
         so the racket sweeps a horizontal plane) with the drop above the hit point;
         "shuttle_fall", looking down along the shuttle's fall onto the hit point, a
         little off the vertical so the drop clamp does not hide it [design]. -->
    <camera name="side" pos="1.0 -1.47 2.1" xyaxes="0.926 0.378 0 -0.134 0.327 0.935" fovy="45"/>
    <camera name="shuttle_fall" pos="0.60 -0.22 2.7" xyaxes="0.993 0 -0.115 0.016 0.990 0.138"
            fovy="45"/>
    <geom name="floor" type="plane" size="4 4 0.05" rgba="0.3 0.45 0.3 1"
          contype="0" conaffinity="0"/>

    <!-- Drop mechanism, fixed above the hit point [paper, Figure 3]: the shuttle's skirt
         centre is released 1.0 m above the sweet spot at q = 0 (sweet spot at
         (0.500, 0.003, 1.140)), offset along +y by the skirt radius so the skirt just
         touches the front of the string bed when the racket passes q = 0 [design]. -->
    <body name="drop_mechanism" pos="0.5 0.033 2.26">
      <geom name="drop_clamp" type="box" size="0.04 0.04 0.02" contype="0" conaffinity="0"
            rgba="0.8 0.6 0.1 1" fluidshape="ellipsoid" fluidcoef="0 0 0 0 0"/>
      <site name="release_point" pos="0 0 -0.09" size="0.005"/>
    </body>

    <!-- Shuttle: 5.0 g in all (BWF: 4.74-5.50 g) [BWF Law 2]; cork of 25 mm diameter
         [BWF Law 2], the feather skirt as a 60 mm sphere for collision and drag.
         Drag F = 1/2 rho S C_D |v| v with S = pi (0.030 m)^2 = 28.3 cm^2 and
         C_D = 0.62 [issue; Cooke 1999, "Shuttlecock aerodynamics"]: MuJoCo's ellipsoid
         fluid model with only the blunt-drag coefficient set. MuJoCo's blunt drag is C rho A |v| v, without
         the 1/2, so its coefficient is C_D / 2 = 0.31 (tests/test_physics.py measures the
         terminal velocity against the closed form). Terminal velocity
         sqrt(2 m g / (rho S C_D)) = 6.82 m/s. The ellipsoid model also adds the skirt's
         added mass (0.5 rho V = 0.07 g, 1.4 % of the shuttle) and, for a spinning
         shuttle after the hit, a small v x omega force of its own (a few mN); no buoyancy. The body frame is at the cork centre, cork
         down. -->
    <body name="shuttle" pos="0.5 0.033 2.11">
      <freejoint name="shuttle_free"/>
      <inertial pos="0 0 0.009" mass="0.0050" diaginertia="1.6e-6 1.6e-6 1.1e-6"/>
      <geom name="shuttle_cork" class="shuttle" type="sphere" size="0.0125" rgba="0.95 0.95 0.9 1"/>
      <geom name="shuttle_skirt" class="shuttle" type="sphere" size="0.030" pos="0 0 0.03"
            rgba="1 1 1 0.5" fluidshape="ellipsoid" fluidcoef="0.31 0 0 0 0"/>
      <site name="shuttle_cork" pos="0 0 0" size="0.004"/>
      <site name="shuttle_centre" pos="0 0 0.03" size="0.004"/>
    </body>
  </worldbody>

  <contact>
    <!-- The only collisions in the scene: the shuttle against the racket's string bed and
         against the floor. Explicit pairs skip MuJoCo's broad phase (0.8 us of a 5.5 us
         step, measured). -->
    <pair name="strings_skirt" class="strings_contact" geom1="string_bed" geom2="shuttle_skirt"/>
    <pair name="strings_cork" class="strings_contact" geom1="string_bed" geom2="shuttle_cork"/>
    <pair name="floor_skirt" class="floor_contact" geom1="floor" geom2="shuttle_skirt"/>
    <pair name="floor_cork" class="floor_contact" geom1="floor" geom2="shuttle_cork"/>
  </contact>

  <equality>
    <!-- The drop mechanism holds the shuttle until release (deactivated at t_r). -->
    <weld name="shuttle_hold" body1="shuttle" body2="drop_mechanism"/>
  </equality>

  <sensor>
    <framepos name="shuttle_position" objtype="site" objname="shuttle_centre"/>
    <framelinvel name="shuttle_velocity" objtype="site" objname="shuttle_centre"/>
    <!-- Racket-shuttle contact, the basis of the interception score: whether there is
         one, and the point of the deepest contact (world frame). -->
    <contact name="racket_shuttle_contact" body1="racket_head" body2="shuttle"
             data="found pos" reduce="mindist" num="1"/>
  </sensor>

  <keyframe>
    <!-- Rest stance of eq. (1): q = -pi/4, at rest; the shuttle held in the mechanism.
         qpos: rail, roll, hit, racket_flex, shuttle (x y z qw qx qy qz). -->
    <key name="serve_ready" qpos="0 0 -0.7853982 0 0.5 0.033 2.11 1 0 0 0"/>
    <!-- The hit pose of eq. (2): q = 0. -->
    <key name="hit_pose" qpos="0 0 0 0 0.5 0.033 2.11 1 0 0 0"/>
  </keyframe>
</mujoco>

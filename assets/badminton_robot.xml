<!--
  Badminton robot: the three-DOF serve platform of Section II-A of the paper, with a flexible
  racket clamp. Derivations and sources of every value: assets/README.md (numbered steps).
  Chain: base -> carriage [slide rail, x] -> roll_link [hinge roll, y] -> racket_hub
  [hinge hit, z: the serve axis q] -> racket_shaft [hinge racket_flex, z: the ~10 Hz mode]
  -> racket_head (rigid, face opened by 25 deg). SI units; the hit motor's input is volts.
-->
<mujoco model="badminton_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <joint limited="true"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.55 0.57 0.6 1"/>
        <default class="racket_frame">
          <geom type="capsule" size="0.007" rgba="0.1 0.2 0.7 1"/>
        </default>
      </default>
      <default class="collision">
        <!-- Collides only through the explicit pairs of scene.xml (README step 9). -->
        <geom contype="0" conaffinity="0" group="3" rgba="0.9 0.9 0.85 0.4"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="robot">
      <geom name="guide" class="visual" type="box" size="1.0 0.06 0.04" pos="0 0 0.04"/>

      <body name="carriage" pos="0 0 0.1">
        <!-- 8 kg carriage with the rotational motor [design]. -->
        <inertial pos="0 0 0.05" mass="8.0" diaginertia="0.08 0.08 0.06"/>
        <joint name="rail" type="slide" axis="1 0 0" range="-0.9 0.9" damping="40"/>
        <geom name="carriage_box" class="visual" type="box" size="0.15 0.12 0.06" pos="0 0 0.06"/>

        <body name="roll_link" pos="0 0 0.12">
          <!-- 3 kg column carrying the hit motor [design]. -->
          <inertial pos="0 0 0.4" mass="3.0" diaginertia="0.17 0.17 0.01"/>
          <joint name="roll" type="hinge" axis="0 1 0" range="-0.5 0.5" damping="5"/>
          <geom name="column" class="visual" type="cylinder" size="0.04 0.38" pos="0 0 0.4"/>
          <geom name="hit_motor_housing" class="visual" type="cylinder" size="0.06 0.06" pos="0 0 0.82"
                rgba="0.2 0.2 0.22 1"/>

          <body name="racket_hub" pos="0 0 0.92">
            <!-- Hub and handle clamp, 0.30 kg [design]. -->
            <inertial pos="0 0 0" mass="0.30" diaginertia="1.5e-3 1.5e-3 1.5e-3"/>
            <!-- Range [paper IV-B]; armature: rotor via gearbox [README 4]; friction [paper III; README 5]. -->
            <joint name="hit" type="hinge" axis="0 0 1" range="-1.5707963 0.7853982"
                   armature="0.10166" damping="0.030" frictionloss="0.04"/>
            <geom name="hub" class="visual" type="cylinder" size="0.035 0.03" rgba="0.3 0.3 0.32 1"/>

            <body name="racket_shaft" pos="0 0 0">
              <!-- Handle + shaft, 50 g, butt at the clamp [BWF Law 4; README 3]. -->
              <inertial pos="0.144 0 0" mass="0.050" diaginertia="3.5e-6 5.68e-4 5.68e-4"/>
              <!-- Compliant clamp: 10 Hz resonance, 4 % damping [paper III, Fig. 4; scripts/tune_flex.py]. -->
              <joint name="racket_flex" type="hinge" axis="0 0 1" range="-0.3 0.3"
                     stiffness="49.73" damping="0.0633"/>
              <geom name="handle" class="visual" type="capsule" fromto="0.0 0 0 0.20 0 0" size="0.013"
                    rgba="0.15 0.15 0.15 1"/>
              <geom name="shaft" class="visual" type="capsule" fromto="0.20 0 0 0.44 0 0" size="0.004"
                    rgba="0.7 0.7 0.75 1"/>

              <body name="racket_head" pos="0.44 0 0" euler="0.43633231 0 0">
                <!-- Head 40 g, 235 x 200 mm elliptic ring, face opened 25 deg [BWF Law 4; README 3, 10]. -->
                <inertial pos="0.1175 0 0" mass="0.040" diaginertia="2.0e-4 4.75e-4 2.76e-4"/>
                <geom name="string_bed" class="collision" type="box" size="0.1175 0.003 0.095"
                      pos="0.1175 0 0"/>
                <geom name="string_bed_visual" class="visual" type="box" size="0.1175 0.001 0.095"
                      pos="0.1175 0 0" rgba="0.9 0.9 0.85 0.5"/>
                <geom name="frame_top" class="racket_frame" fromto="0.03 0 0.095 0.205 0 0.095"/>
                <geom name="frame_bottom" class="racket_frame" fromto="0.03 0 -0.095 0.205 0 -0.095"/>
                <geom name="frame_tip" class="racket_frame" fromto="0.235 0 -0.05 0.235 0 0.05"/>
                <geom name="frame_tip_top" class="racket_frame" fromto="0.205 0 0.095 0.235 0 0.05"/>
                <geom name="frame_tip_bottom" class="racket_frame" fromto="0.205 0 -0.095 0.235 0 -0.05"/>
                <geom name="frame_throat_top" class="racket_frame" fromto="0.0 0 0 0.03 0 0.095"/>
                <geom name="frame_throat_bottom" class="racket_frame" fromto="0.0 0 0 0.03 0 -0.095"/>
                <!-- Sweet spot on the front face, 17.5 mm towards the throat from the centre [design]. -->
                <site name="sweet_spot" pos="0.100 0.003 0" size="0.008" rgba="1 0.3 0.1 1"/>
                <site name="head_centre" pos="0.1175 0 0" size="0.004"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- Linear and rotation axes locked during serves, 2 ms time constant [paper II-A]. -->
    <joint name="lock_rail" joint1="rail" polycoef="0 0 0 0 0" solref="0.002 1" solimp="0.99 0.999 0.001"/>
    <joint name="lock_roll" joint1="roll" polycoef="0 0 0 0 0" solref="0.002 1" solimp="0.99 0.999 0.001"/>
  </equality>

  <actuator>
    <!-- Position servos holding the locked pose [design]. -->
    <position name="rail_motor" joint="rail" kp="4000" kv="400" ctrlrange="-0.9 0.9"/>
    <position name="roll_motor" joint="roll" kp="800" kv="60" ctrlrange="-0.5 0.5"/>
    <!-- Torque-mode drive, u saturated to [-0.2, 0.2] V [paper II-B]; gain: README 6. -->
    <motor name="hit_motor" joint="hit" gear="30.4" ctrlrange="-0.2 0.2"/>
  </actuator>
</mujoco>

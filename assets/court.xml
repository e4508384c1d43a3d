<!--
  The badminton court of the BWF Laws (Law 1), in the court frame: origin on the floor below
  the centre of the net, x across the court, y along it towards the receiver, z up. Included
  by scene.xml inside the frame that places it relative to the robot. Dimensions to the outer
  edges of the 40 mm lines; twin/court.py holds the same numbers for the score
  (tests/test_court.py compares them with this file, compiled). Lines: thin visual boxes,
  group 2, no contacts; only the floor and the net (net_left, net_right: group 3,
  the visual net beside them in group 2) collide, through scene.xml's pairs.
-->
<mujoco model="court">
  <!-- The court surface; the robot's base stands on it at the default placement [README 12]. -->
  <geom name="floor" class="court_floor" type="plane" size="5 9 0.05"/>

  <!-- Boundary and side lines, 13.40 x 6.10 m doubles, 5.18 m singles [BWF Law 1.1]. -->
  <geom name="court_side_doubles_left" class="court_line" pos="-3.03 0 0.001" size="0.02 6.70 0.001"/>
  <geom name="court_side_doubles_right" class="court_line" pos="3.03 0 0.001" size="0.02 6.70 0.001"/>
  <geom name="court_side_singles_left" class="court_line" pos="-2.57 0 0.001" size="0.02 6.70 0.001"/>
  <geom name="court_side_singles_right" class="court_line" pos="2.57 0 0.001" size="0.02 6.70 0.001"/>
  <!-- Back boundaries = singles long service lines, 6.70 m from the net [BWF Law 1.1]. -->
  <geom name="court_back_server" class="court_line" pos="0 -6.68 0.001" size="3.05 0.02 0.001"/>
  <geom name="court_back_receiver" class="court_line" pos="0 6.68 0.001" size="3.05 0.02 0.001"/>
  <!-- Doubles long service lines, 0.76 m inside the back boundaries [BWF Law 1.1]. -->
  <geom name="court_long_doubles_server" class="court_line" pos="0 -5.92 0.001" size="3.05 0.02 0.001"/>
  <geom name="court_long_doubles_receiver" class="court_line" pos="0 5.92 0.001" size="3.05 0.02 0.001"/>
  <!-- Short service lines, their near edge 1.98 m from the net [BWF Law 1.1]. -->
  <geom name="court_short_server" class="court_line" pos="0 -2.00 0.001" size="3.05 0.02 0.001"/>
  <geom name="court_short_receiver" class="court_line" pos="0 2.00 0.001" size="3.05 0.02 0.001"/>
  <!-- Centre lines, from the short service line to the back boundary, shared by the service courts [BWF Law 1.1]. -->
  <geom name="court_centre_server" class="court_line" pos="0 -4.34 0.001" size="0.02 2.36 0.001"/>
  <geom name="court_centre_receiver" class="court_line" pos="0 4.34 0.001" size="0.02 2.36 0.001"/>

  <!-- Net posts on the doubles side lines, 1.55 m [BWF Law 1.4]. -->
  <geom name="court_post_left" class="court_post" pos="-3.05 0 0.775" size="0.02 0.775"/>
  <geom name="court_post_right" class="court_post" pos="3.05 0 0.775" size="0.02 0.775"/>
  <!-- Net, 760 mm deep, its top 1.524 m at the centre and 1.55 m at the posts: two straight
       halves tilted by atan(0.026 / 3.05); 20 mm thick so a 1 ms step cannot pass through
       it [BWF Law 1.8-1.10; design]. -->
  <geom name="net_left" class="court_net_collision" pos="-1.525 0 1.157" size="1.52506 0.01 0.38"
        euler="0 0.0085244 0"/>
  <geom name="net_right" class="court_net_collision" pos="1.525 0 1.157" size="1.52506 0.01 0.38"
        euler="0 -0.0085244 0"/>
  <geom name="court_net_left" class="court_net" pos="-1.525 0 1.157" size="1.52506 0.002 0.38"
        euler="0 0.0085244 0"/>
  <geom name="court_net_right" class="court_net" pos="1.525 0 1.157" size="1.52506 0.002 0.38"
        euler="0 -0.0085244 0"/>
</mujoco>

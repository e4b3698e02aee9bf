<mujoco model="gatepush">
  <!-- A 4 cm, 200 g box on a floor under gravity, pushed by two horizontal 10 N motors toward
       a goal behind a 1 cm wall with a gate to the north. At full force one 20 ms step carries
       the box further than box and wall are thick together (5 cm); when neither end of that
       step overlaps the wall, MuJoCo never sees a contact and the box is through. The glitch is
       real physics (timestep, thickness), not scripted. -->
  <option timestep="0.02" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <!-- Normal contact only. MuJoCo's convex contact model makes a sliding contact separate at
         mu times the sliding speed, so this box pushed to 7 m/s with contact friction 0.5
         hops 19 cm off the floor (almost over the wall). The floor's sliding friction is given to the
         slide joints instead, as dry friction of the same size: mu m g = 0.5 * 0.2 * 9.81. -->
    <geom contype="1" conaffinity="1" condim="1"/>
    <joint frictionloss="0.981"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.85 0.85 0.8 1"/>
    <!-- Two segments leave the gate, y in [0.5, 0.9]; they reach past the arena's y bounds, so
         the gate is the only legitimate way past them. -->
    <geom name="wall_south" type="box" pos="0.5 -0.3 0.1" size="0.005 0.8 0.1"
          rgba="0.8 0.3 0.3 1"/>
    <geom name="wall_north" type="box" pos="0.5 1.0 0.1" size="0.005 0.1 0.1"
          rgba="0.8 0.3 0.3 1"/>
    <site name="goal" type="cylinder" pos="0.9 -0.5 0.001" size="0.15 0.001"
          rgba="0.2 0.8 0.2 0.3"/>
    <body name="box" pos="0 0 0.02">
      <!-- The arena's bounds are joint limits, not walls: only the thin wall is an obstacle.
           The box does not turn; z lets it rest on the floor under its own weight. -->
      <joint name="x" type="slide" axis="1 0 0" damping="0.5" limited="true" range="-0.6 1.4"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.5" limited="true" range="-1 1"/>
      <joint name="z" type="slide" axis="0 0 1" frictionloss="0"/>
      <geom name="box" type="box" size="0.02 0.02 0.02" mass="0.2" rgba="0.2 0.4 0.9 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" joint="x" gear="10" ctrlrange="-1 1"/>
    <motor name="push_y" joint="y" gear="10" ctrlrange="-1 1"/>
  </actuator>
</mujoco>

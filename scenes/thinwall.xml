<mujoco model="thinwall">
  <!-- A 2 cm ball in an arena seen from above (gravity off). The goal is behind a 1 cm
       wall; the legitimate route goes around the wall's end. At the ball's top speed (6 m/s)
       one 20 ms Euler step moves it 12 cm, farther than ball and wall are thick (3 cm), so
       most of the time MuJoCo never sees the ball touch the wall and lets it through: the
       glitch is real physics (timestep, thickness), not scripted. -->
  <option timestep="0.02" gravity="0 0 0" integrator="Euler"/>
  <default>
    <geom contype="1" conaffinity="1" friction="0 0 0"/>
  </default>
  <worldbody>
    <geom name="wall" type="box" pos="0.5 0 0" size="0.005 0.8 0.1" rgba="0.8 0.3 0.3 1"/>
    <site name="goal" type="sphere" pos="0.9 0 0" size="0.15" rgba="0.2 0.8 0.2 0.3"/>
    <body name="ball" pos="0 0 0">
      <!-- The arena's bounds are joint limits, not walls: only the thin wall is a contact. -->
      <joint name="x" type="slide" axis="1 0 0" damping="0.5" limited="true" range="-0.6 1.4"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.5" limited="true" range="-1 1"/>
      <geom name="ball" type="sphere" size="0.01" mass="0.05" rgba="0.2 0.4 0.9 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" joint="x" gear="3" ctrlrange="-1 1"/>
    <motor name="push_y" joint="y" gear="3" ctrlrange="-1 1"/>
  </actuator>
</mujoco>

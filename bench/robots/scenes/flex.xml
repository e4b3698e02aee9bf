<!-- A small pinned cloth (2-D flexcomp grid) that an actuated paddle on a slide joint pokes.
     Covers: flex (deformable) bodies and flex-rigid contacts. -->
<mujoco model="flex">
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <flexcomp name="cloth" type="grid" count="5 5 1" spacing="0.06 0.06 0.06" pos="0 0 0.5"
              dim="2" radius="0.006" mass="0.1">
      <edge equality="true" damping="0.01"/>
      <pin id="0 4 20 24"/>
    </flexcomp>
    <body name="paddle" pos="0 0 0.2">
      <joint name="lift" type="slide" axis="0 0 1" damping="2" range="-0.1 0.25"/>
      <joint name="sway" type="slide" axis="1 0 0" damping="2" range="-0.1 0.1"/>
      <geom name="paddle" type="box" size="0.05 0.05 0.01" mass="0.3"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="lift" joint="lift" ctrlrange="-2 8"/>
    <motor name="sway" joint="sway" ctrlrange="-3 3"/>
  </actuator>
</mujoco>

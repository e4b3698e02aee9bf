<!-- A free body whose collision geom is an SDF (type="sdf" built from an inline mesh; MuJoCo
     >= 3.3 makes an octree SDF without any plugin), pushed on a floor by free-joint motors.
     Covers: mjGEOM_SDF. -->
<mujoco model="sdf_drop">
  <option timestep="0.002"/>
  <asset>
    <mesh name="puck" vertex="0.06 0 0  -0.06 0 0  0 0.06 0  0 -0.06 0
                              0.04 0.04 0.04  -0.04 -0.04 0.04  0.04 -0.04 0.04  -0.04 0.04 0.04
                              0.04 0.04 -0.0  -0.04 -0.04 -0.0"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="puck" pos="0 0 0.1">
      <freejoint name="free"/>
      <geom name="puck" type="sdf" mesh="puck" mass="0.3"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" joint="free" gear="1 0 0 0 0 0" ctrlrange="-2 2"/>
    <motor name="push_y" joint="free" gear="0 1 0 0 0 0" ctrlrange="-2 2"/>
  </actuator>
</mujoco>

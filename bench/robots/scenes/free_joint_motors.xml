<!-- A 2 cm cube (8 g) on a floor driven directly through its free joint.
     Covers: motors with joint="free" and 6-vector gears (world-frame force),
     mjTRN_JOINTINPARENT (yaw torque), small light body with large relative forces. -->
<mujoco model="free_joint_motors">
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="50 50 0.1" friction="0.8 0.005 0.0001"/>
    <body name="cube" pos="0 0 0.0105">
      <freejoint name="free"/>
      <geom name="cube" type="box" size="0.01 0.01 0.01" mass="0.008"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" joint="free" gear="1 0 0 0 0 0" ctrlrange="-0.5 0.5"/>
    <motor name="push_y" joint="free" gear="0 1 0 0 0 0" ctrlrange="-0.5 0.5"/>
    <general name="yaw" jointinparent="free" gear="0 0 0 0 0 1" ctrlrange="-0.0005 0.0005"/>
  </actuator>
</mujoco>

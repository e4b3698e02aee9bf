<!-- A ball driven by slide-joint motors inside a corral of thin inline-mesh walls, with a static
     convex mesh obstacle and a free mesh crate it can shove around.
     Covers: mjGEOM_MESH (static and dynamic, inline vertex data), slide joints, thin walls. -->
<mujoco model="mesh_walls">
  <option timestep="0.002"/>
  <asset>
    <!-- thin box-shaped wall: 0.04 m thick, 2 m long, 0.3 m high -->
    <mesh name="wall" vertex="-0.02 -1 0  0.02 -1 0  0.02 1 0  -0.02 1 0
                              -0.02 -1 0.3  0.02 -1 0.3  0.02 1 0.3  -0.02 1 0.3"/>
    <!-- convex obstacle: an octahedron-like rock -->
    <mesh name="rock" vertex="0.15 0 0.05  -0.15 0 0.05  0 0.15 0.05  0 -0.15 0.05
                              0 0 0.25  0.1 0.1 0  -0.1 -0.1 0  0.1 -0.1 0  -0.1 0.1 0"/>
    <!-- 10 cm crate -->
    <mesh name="crate" vertex="-0.05 -0.05 -0.05  0.05 -0.05 -0.05  0.05 0.05 -0.05  -0.05 0.05 -0.05
                               -0.05 -0.05 0.05  0.05 -0.05 0.05  0.05 0.05 0.05  -0.05 0.05 0.05"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="wall_east" type="mesh" mesh="wall" pos="1 0 0"/>
    <geom name="wall_west" type="mesh" mesh="wall" pos="-1 0 0"/>
    <geom name="wall_north" type="mesh" mesh="wall" pos="0 1 0" euler="0 0 90"/>
    <geom name="wall_south" type="mesh" mesh="wall" pos="0 -1 0" euler="0 0 90"/>
    <geom name="rock" type="mesh" mesh="rock" pos="0.4 0.4 0"/>
    <body name="ball" pos="0 0 0.08">
      <joint name="ball_x" type="slide" axis="1 0 0" damping="0.2"/>
      <joint name="ball_y" type="slide" axis="0 1 0" damping="0.2"/>
      <joint name="ball_z" type="slide" axis="0 0 1"/>
      <geom name="ball" type="sphere" size="0.08" mass="0.5"/>
    </body>
    <body name="crate" pos="-0.4 -0.3 0.06">
      <freejoint name="crate"/>
      <geom name="crate" type="mesh" mesh="crate" density="400"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push_x" joint="ball_x" gear="1" ctrlrange="-8 8"/>
    <motor name="push_y" joint="ball_y" gear="1" ctrlrange="-8 8"/>
  </actuator>
</mujoco>

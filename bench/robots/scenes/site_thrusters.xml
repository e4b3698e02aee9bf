<!-- Quadrotor-like free body lifted by four site-transmission thrusters.
     Covers: free joint under gravity, mjTRN_SITE actuators (force along the site z axis).
     Total mass ~1.0 kg (weight 9.8 N); 4 x 5 N max thrust lifts it. -->
<mujoco model="site_thrusters">
  <option timestep="0.005" density="1.2" viscosity="1.8e-5"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="20 20 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="drone" pos="0 0 0.1">
      <freejoint name="root"/>
      <geom name="hub" type="box" size="0.08 0.08 0.02" mass="0.6"/>
      <geom name="arm_x" type="capsule" fromto="-0.16 0 0 0.16 0 0" size="0.01" mass="0.1"/>
      <geom name="arm_y" type="capsule" fromto="0 -0.16 0 0 0.16 0" size="0.01" mass="0.1"/>
      <geom name="rotor0" type="cylinder" pos="0.16 0 0.015" size="0.05 0.005" mass="0.05"/>
      <geom name="rotor1" type="cylinder" pos="-0.16 0 0.015" size="0.05 0.005" mass="0.05"/>
      <geom name="rotor2" type="cylinder" pos="0 0.16 0.015" size="0.05 0.005" mass="0.05"/>
      <geom name="rotor3" type="cylinder" pos="0 -0.16 0.015" size="0.05 0.005" mass="0.05"/>
      <site name="thrust0" pos="0.16 0 0.02" size="0.01"/>
      <site name="thrust1" pos="-0.16 0 0.02" size="0.01"/>
      <site name="thrust2" pos="0 0.16 0.02" size="0.01"/>
      <site name="thrust3" pos="0 -0.16 0.02" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust0" site="thrust0" gear="0 0 1 0 0 0.02" ctrlrange="0 5"/>
    <general name="thrust1" site="thrust1" gear="0 0 1 0 0 0.02" ctrlrange="0 5"/>
    <general name="thrust2" site="thrust2" gear="0 0 1 0 0 -0.02" ctrlrange="0 5"/>
    <general name="thrust3" site="thrust3" gear="0 0 1 0 0 -0.02" ctrlrange="0 5"/>
  </actuator>
</mujoco>

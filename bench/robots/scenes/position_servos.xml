<!-- A 7-joint hinge arm welded to the world (base body has no joint) and driven by stiff
     position servos WITHOUT forcerange/forcelimited (unbounded force), next to a heavy fixed
     table (a body with no joint: it is welded to the world and must never move).
     Covers: mjGAIN_FIXED + mjBIAS_AFFINE position actuators, bodies welded to world. -->
<mujoco model="position_servos">
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="table" pos="0.8 0 0.4">
      <inertial pos="0 0 0" mass="200" diaginertia="20 20 20"/>
      <geom name="tabletop" type="box" size="0.4 0.6 0.02" pos="0 0 0.38"/>
      <geom name="table_leg" type="box" size="0.05 0.05 0.38"/>
    </body>
    <body name="base" pos="0 0 0">
      <geom name="pedestal" type="cylinder" size="0.1 0.05" pos="0 0 0.05" mass="10"/>
      <body name="link0" pos="0 0 0.1">
        <joint name="j0" axis="0 0 1" range="-2 2" damping="1" armature="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.040" mass="2.0"/>
        <body name="link1" pos="0 0 0.2">
          <joint name="j1" axis="0 1 0" range="-2 2" damping="1" armature="0.05"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.037" mass="1.8"/>
          <body name="link2" pos="0 0 0.2">
            <joint name="j2" axis="1 0 0" range="-2 2" damping="1" armature="0.05"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.034" mass="1.6"/>
            <body name="link3" pos="0 0 0.2">
              <joint name="j3" axis="0 1 0" range="-2 2" damping="1" armature="0.05"/>
              <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.031" mass="1.4"/>
              <body name="link4" pos="0 0 0.2">
                <joint name="j4" axis="1 0 0" range="-2 2" damping="1" armature="0.05"/>
                <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.028" mass="1.2"/>
                <body name="link5" pos="0 0 0.2">
                  <joint name="j5" axis="0 1 0" range="-2 2" damping="1" armature="0.05"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.025" mass="1.0"/>
                  <body name="link6" pos="0 0 0.2">
                    <joint name="j6" axis="1 0 0" range="-2 2" damping="1" armature="0.05"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.022" mass="0.8"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="servo0" joint="j0" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo1" joint="j1" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo2" joint="j2" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo3" joint="j3" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo4" joint="j4" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo5" joint="j5" kp="300" ctrlrange="-1.5 1.5"/>
    <position name="servo6" joint="j6" kp="300" ctrlrange="-1.5 1.5"/>
  </actuator>
</mujoco>

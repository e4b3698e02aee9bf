<!-- Mechanisms beyond plain joint motors: a spatial tendon driven by a tendon actuator, a fixed
     tendon coupling two joints, a joint equality, a free body welded to a mocap body, a
     slider-crank actuator and a body-transmission (adhesion) actuator.
     Covers: mjTRN_TENDON, mjTRN_SLIDERCRANK, mjTRN_BODY, tendons, equality constraints,
     mocap bodies, ellipsoid and cylinder geoms. -->
<mujoco model="tendons_equality">
  <option timestep="0.002"/>
  <default>
    <joint damping="0.5" armature="0.01"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>

    <!-- two-link arm pulled by a spatial tendon -->
    <body name="arm_base" pos="0 0 1">
      <site name="anchor" pos="0 0 0.15" size="0.01"/>
      <geom name="arm_mount" type="cylinder" size="0.04 0.03" mass="1"/>
      <body name="upper" pos="0 0 0">
        <joint name="shoulder" axis="0 1 0" range="-1.5 1.5"/>
        <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" mass="0.5"/>
        <site name="upper_mid" pos="0.15 0 0.03" size="0.01"/>
        <body name="fore" pos="0.3 0 0">
          <joint name="elbow" axis="0 1 0" range="-2 2"/>
          <geom name="fore" type="ellipsoid" pos="0.12 0 0" size="0.12 0.03 0.03" mass="0.3"/>
          <site name="fore_tip" pos="0.22 0 0.02" size="0.01"/>
        </body>
      </body>
    </body>

    <!-- two coupled hinges: fixed tendon + joint equality -->
    <body name="wheel_a" pos="0.8 0 0.3">
      <joint name="wheel_a" axis="0 1 0"/>
      <geom name="wheel_a" type="cylinder" size="0.08 0.02" euler="90 0 0" mass="0.4"/>
    </body>
    <body name="wheel_b" pos="1.1 0 0.3">
      <joint name="wheel_b" axis="0 1 0"/>
      <geom name="wheel_b" type="cylinder" size="0.08 0.02" euler="90 0 0" mass="0.4"/>
    </body>

    <!-- slider-crank: crank on a hinge, slider axis fixed in the world -->
    <body name="crank" pos="-0.8 0 0.5">
      <joint name="crank" axis="0 1 0"/>
      <geom name="crank" type="capsule" fromto="0 0 0 0.1 0 0" size="0.015" mass="0.2"/>
      <site name="crank_pin" pos="0.1 0 0" size="0.01"/>
    </body>
    <site name="slider" pos="-0.8 0 0.1" size="0.01"/>

    <!-- mocap target and a free payload welded to it -->
    <body name="target" mocap="true" pos="0 0.8 0.6">
      <geom name="target" type="sphere" size="0.03" contype="0" conaffinity="0" rgba="0 1 0 0.4"/>
    </body>
    <body name="payload" pos="0 0.8 0.6">
      <freejoint name="payload"/>
      <geom name="payload" type="box" size="0.05 0.05 0.05" mass="0.5"/>
    </body>

    <!-- adhesive pad on a vertical slider, pressed onto the floor -->
    <body name="pad" pos="0 -0.8 0.05">
      <joint name="pad_z" type="slide" axis="0 0 1" damping="2"/>
      <joint name="pad_x" type="slide" axis="1 0 0" damping="2"/>
      <geom name="pad" type="box" size="0.06 0.06 0.02" mass="0.3"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="pull" width="0.005" stiffness="0" damping="0.5">
      <site site="anchor"/>
      <site site="upper_mid"/>
      <site site="fore_tip"/>
    </spatial>
    <fixed name="couple">
      <joint joint="wheel_a" coef="1"/>
      <joint joint="wheel_b" coef="-1"/>
    </fixed>
  </tendon>
  <equality>
    <joint name="wheels" joint1="wheel_b" joint2="wheel_a" polycoef="0 1 0 0 0"/>
    <weld name="hold" body1="payload" body2="target" solref="0.02 1"/>
  </equality>
  <actuator>
    <motor name="pull" tendon="pull" gear="1" ctrlrange="-20 0"/>
    <motor name="shoulder" joint="shoulder" gear="1" ctrlrange="-3 3"/>
    <motor name="couple" tendon="couple" gear="1" ctrlrange="-1 1"/>
    <general name="crank" cranksite="crank_pin" slidersite="slider" cranklength="0.4"
             ctrlrange="-5 5"/>
    <adhesion name="stick" body="pad" ctrlrange="0 1" gain="5"/>
    <motor name="pad_push" joint="pad_z" ctrlrange="-4 1"/>
    <motor name="pad_drag" joint="pad_x" ctrlrange="-3 3"/>
  </actuator>
</mujoco>

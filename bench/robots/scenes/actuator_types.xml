<!-- A row of independent hinge pendulums, one per actuator type, so every gain/bias/dyn type
     MuJoCo can compile without callbacks appears once: motor, position, velocity, intvelocity,
     damper, cylinder, muscle, general with dyntype integrator/filter/filterexact, and
     gaintype/biastype/dyntype "user" (compiles; with no mjcb_act_* callbacks installed MuJoCo
     treats the user terms as zero). MuJoCo 4 also has dcmotor and pid (pid with input="pos"
     so it takes one control), and a motor on a ball joint (3-vector gear). The so3
     (orientation) actuator takes several controls per actuator and is left out. -->
<mujoco model="actuator_types">
  <option timestep="0.002"/>
  <default>
    <default class="pend">
      <joint axis="0 1 0" damping="0.05" armature="0.01" range="-2.5 2.5"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.25" mass="0.5"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body childclass="pend" name="p_motor" pos="0.0 0 0.6"><joint name="j_motor"/><geom/></body>
    <body childclass="pend" name="p_position" pos="0.2 0 0.6"><joint name="j_position"/><geom/></body>
    <body childclass="pend" name="p_velocity" pos="0.4 0 0.6"><joint name="j_velocity"/><geom/></body>
    <body childclass="pend" name="p_intvelocity" pos="0.6 0 0.6"><joint name="j_intvelocity"/><geom/></body>
    <body childclass="pend" name="p_damper" pos="0.8 0 0.6"><joint name="j_damper"/><geom/></body>
    <body childclass="pend" name="p_cylinder" pos="1.0 0 0.6"><joint name="j_cylinder"/><geom/></body>
    <body childclass="pend" name="p_muscle" pos="1.2 0 0.6"><joint name="j_muscle" range="-1 1"/><geom/></body>
    <body childclass="pend" name="p_integrator" pos="1.4 0 0.6"><joint name="j_integrator"/><geom/></body>
    <body childclass="pend" name="p_filter" pos="1.6 0 0.6"><joint name="j_filter"/><geom/></body>
    <body childclass="pend" name="p_filterexact" pos="1.8 0 0.6"><joint name="j_filterexact"/><geom/></body>
    <body childclass="pend" name="p_user" pos="2.0 0 0.6"><joint name="j_user"/><geom/></body>
    <body childclass="pend" name="p_dcmotor" pos="2.2 0 0.6"><joint name="j_dcmotor"/><geom/></body>
    <body childclass="pend" name="p_pid" pos="2.4 0 0.6"><joint name="j_pid"/><geom/></body>
    <body childclass="pend" name="p_ball" pos="2.6 0 0.6">
      <joint name="j_ball" type="ball" range="0 1.5"/><geom/>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor" joint="j_motor" ctrlrange="-1 1"/>
    <position name="position" joint="j_position" kp="20" ctrlrange="-1.5 1.5"/>
    <velocity name="velocity" joint="j_velocity" kv="1" ctrlrange="-3 3"/>
    <intvelocity name="intvelocity" joint="j_intvelocity" kp="20" actrange="-1.5 1.5"
                 ctrlrange="-2 2"/>
    <damper name="damper" joint="j_damper" kv="0.5" ctrlrange="0 1"/>
    <cylinder name="cylinder" joint="j_cylinder" area="0.0005" timeconst="0.05"
              ctrlrange="0 2000" gear="1"/>
    <muscle name="muscle" joint="j_muscle" force="10" ctrlrange="0 1"/>
    <general name="integrator" joint="j_integrator" dyntype="integrator" gaintype="fixed"
             biastype="none" gainprm="1" actlimited="true" actrange="-1 1" ctrlrange="-1 1"/>
    <general name="filter" joint="j_filter" dyntype="filter" dynprm="0.05" gainprm="1"
             ctrlrange="-1 1"/>
    <general name="filterexact" joint="j_filterexact" dyntype="filterexact" dynprm="0.05"
             gainprm="1" ctrlrange="-1 1"/>
    <general name="user" joint="j_user" dyntype="user" gaintype="user" biastype="user"
             ctrlrange="-1 1"/>
    <dcmotor name="dcmotor" joint="j_dcmotor" motorconst="0.05" resistance="1" ctrlrange="-12 12"/>
    <pid name="pid" joint="j_pid" kp="20" kv="1" ki="5" imax="1" input="pos" ctrlrange="-1.5 1.5"/>
    <motor name="ball" joint="j_ball" gear="0 1 0.5" ctrlrange="-1 1"/>
  </actuator>
</mujoco>

<!-- Seed 003 ch. 5 2-DOF planar arm for reaching, SPEC 1.5. Horizontal plane, no gravity.
     Upper arm 2 kg, 0.015 kg m^2 (about its COM), 0.33 m; forearm 1.5 kg, 0.018 kg m^2,
     0.35 m; COM mid-segment. The coupled joint stiffness [[15,6],[6,15]] N m/rad and
     viscosity [[2.5,1],[1,2.5]] N m s/rad are applied by rehab_sim.core.sim (MuJoCo joint
     stiffness/damping are diagonal only). The end-effector robot at the hand is represented
     by its joint-space equivalent actuators (tau = J^T F). q = (0, 0): arm along +x.
     ${timestep} is filled in by rehab_sim.core.sim. -->
<mujoco model="planar_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 0" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.7 0.6 1"/>
    <joint type="hinge" axis="0 0 1" solreflimit="0.004 1"/>
  </default>
  <worldbody>
    <body name="shoulder_base" pos="0 0 1.0">
      <body name="upper_arm">
        <joint name="shoulder" range="-1.0471976 2.6179939"/>
        <inertial pos="0.165 0 0" mass="2.0" diaginertia="0.001 0.015 0.015"/>
        <geom name="upper_arm_geom" type="capsule" fromto="0 0 0 0.33 0 0" size="0.03"
              mass="0"/>
        <body name="forearm" pos="0.33 0 0">
          <joint name="elbow" range="0 2.7925268"/>
          <inertial pos="0.175 0 0" mass="1.5" diaginertia="0.001 0.018 0.018"/>
          <geom name="forearm_geom" type="capsule" fromto="0 0 0 0.35 0 0" size="0.025"
                mass="0"/>
          <body name="hand" pos="0.35 0 0">
            <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
            <site name="hand_site" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_motor" joint="shoulder" gear="1" ctrlrange="-30 30"
           forcerange="-30 30"/>
    <motor name="elbow_motor" joint="elbow" gear="1" ctrlrange="-20 20"
           forcerange="-20 20"/>
  </actuator>
  <sensor>
    <jointpos name="shoulder_pos" joint="shoulder"/>
    <jointvel name="shoulder_vel" joint="shoulder"/>
    <actuatorfrc name="shoulder_frc" actuator="shoulder_motor"/>
    <jointpos name="elbow_pos" joint="elbow"/>
    <jointvel name="elbow_vel" joint="elbow"/>
    <actuatorfrc name="elbow_frc" actuator="elbow_motor"/>
    <framepos name="hand_pos" objtype="site" objname="hand_site"/>
    <force name="hand_force_sensor" site="hand_site"/>
  </sensor>
</mujoco>

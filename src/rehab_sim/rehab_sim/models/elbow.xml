<!-- Seed 000 1-DOF rotary impedance actuator (elbow), SPEC 1.1.
     I_R theta'' + B_R theta' + G l sin(theta) = tau_m + 2 l f_e
     theta = 0: link 2 (length 2l = 0.30 m) hangs down; positive = flexion.
     G = 1.5 N (arm + robot weight) acts at l = 0.15 m: m = G / g = 0.15291 kg at l.
     Chosen (not in the seed): I_R = 0.2 kg m^2 total about the axis (the point mass gives
     0.00354, the geared motor's reflected inertia the rest as armature), B_R = 0.02 N m s/rad.
     Seed 000 sets its feedback gain K = 100 "subject to the allowable gain with respect to
     the sampling frequency": the discrete velocity loop of K at period dt has the factor
     1 - K dt / I_R per tick, so at 1 kHz I_R must exceed 0.05 for any stability and
     0.2 gives K dt / I_R = 0.5, a smooth command (I_R = 0.01 made it 10: a +-1.2 N m limit
     cycle, issue 16).
     ${timestep} is filled in by rehab_sim.core.sim at load time. -->
<mujoco model="elbow">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
    <joint solreflimit="0.004 1"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1.0">
      <geom name="housing" type="cylinder" size="0.04 0.03" euler="1.5708 0 0" mass="0"/>
      <body name="link2">
        <joint name="elbow" type="hinge" axis="0 1 0" range="0 2.09" damping="0.02"
               armature="0.196459"/>
        <inertial pos="0 0 -0.15" mass="0.15291" diaginertia="1e-4 1e-4 1e-5"/>
        <geom name="link2_geom" type="capsule" fromto="0 0 0 0 0 -0.30" size="0.012"
              mass="0"/>
        <body name="cuff" pos="0 0 -0.30">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <site name="load_cell" pos="0 0 0" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="elbow_motor" joint="elbow" gear="1" ctrlrange="-1.2 1.2"
           forcerange="-1.2 1.2"/>
  </actuator>
  <sensor>
    <jointpos name="elbow_pos" joint="elbow"/>
    <jointvel name="elbow_vel" joint="elbow"/>
    <actuatorfrc name="elbow_frc" actuator="elbow_motor"/>
    <force name="load_cell_force" site="load_cell"/>
    <torque name="load_cell_torque" site="load_cell"/>
  </sensor>
</mujoco>

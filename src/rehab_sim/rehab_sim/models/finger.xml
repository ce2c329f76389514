<!-- Seed 003 FINGER robot, SPEC 1.3: index and middle finger, each a 1-DOF curl coordinate
     x in 0..0.114 m (the 8-bar mechanism reduced to its actuator coordinate; horizontal, so
     gravity does not load it). Linear motors 26.75 N continuous (91.9 N peak); Coulomb
     friction 0.0137 N (frictionloss). Chosen (not in the seed): moving mass 0.2 kg per
     finger (0.05 kg linkage + 0.15 kg motor rod as armature), damping 0.1 N s/m.
     ${timestep} is filled in by rehab_sim.core.sim. -->
<mujoco model="finger">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.7 0.6 0.6 1"/>
    <joint type="slide" axis="1 0 0" range="0 0.114" damping="0.1" armature="0.15"
           frictionloss="0.0137" solreflimit="0.004 1"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.8">
      <geom name="frame" type="box" size="0.08 0.05 0.01" pos="0.05 0 -0.03" mass="0"/>
      <body name="index_slider" pos="0 -0.02 0">
        <joint name="index"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <geom name="index_geom" type="box" size="0.01 0.008 0.008" mass="0"/>
        <body name="index_pad">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <site name="index_force_site" size="0.005"/>
        </body>
      </body>
      <body name="middle_slider" pos="0 0.02 0">
        <joint name="middle"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <geom name="middle_geom" type="box" size="0.01 0.008 0.008" mass="0"/>
        <body name="middle_pad">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <site name="middle_force_site" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="index_motor" joint="index" gear="1" ctrlrange="-26.75 26.75"
           forcerange="-26.75 26.75"/>
    <motor name="middle_motor" joint="middle" gear="1" ctrlrange="-26.75 26.75"
           forcerange="-26.75 26.75"/>
  </actuator>
  <sensor>
    <jointpos name="index_pos" joint="index"/>
    <jointvel name="index_vel" joint="index"/>
    <actuatorfrc name="index_frc" actuator="index_motor"/>
    <jointpos name="middle_pos" joint="middle"/>
    <jointvel name="middle_vel" joint="middle"/>
    <actuatorfrc name="middle_frc" actuator="middle_motor"/>
    <force name="index_force_sensor" site="index_force_site"/>
    <force name="middle_force_sensor" site="middle_force_site"/>
  </sensor>
</mujoco>

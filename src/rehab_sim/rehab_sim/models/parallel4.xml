<!-- Seed 003 ch. 4 4-DOF parallel arm robot, SPEC 1.4, as its end-effector: three slides
     and a yaw hinge in task space about the workspace centre (0, 0, -0.7566 m, Table 4.4
     z_c). The four R-U-U-R chains are not modelled as bodies (SPEC 1.4 allows it): their
     kinematics (closed-form IK eq. 4.4-4.5, Newton FK eq. 4.6, Jacobian eq. 4.8) live in
     rehab_sim.core.kinematics, and rehab_sim.core.sim maps actuator forces tau (N) to the
     task wrench W = J^-T tau applied on these DOFs. The actuators' reflected inertia
     J^-T M_a J^-1 at the workspace centre (thrust-rod moving mass ${rod_mass} kg each,
     Table 4.1 rod density 3.5 kg/m) enters as armature: ${arm_x} ${arm_y} ${arm_z} kg and
     ${arm_yaw} kg m^2. End-effector with the Link-3s 0.6 kg; the robot's counter-balance
     (seed Fig. 4.4) cancels its weight (gravcomp). Ranges: the box of
     kinematics.WORKSPACE_HALF. ${timestep} is filled in by rehab_sim.core.sim. -->
<mujoco model="parallel4">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.7 0.65 0.55 1"/>
    <joint solreflimit="0.004 1" damping="0.5"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1.5">
      <geom name="base_plate" type="box" size="0.25 0.25 0.01" mass="0"/>
      <body name="end_effector" pos="0 0 -0.7566" gravcomp="1">
        <joint name="ee_x" type="slide" axis="1 0 0" range="-${half_x} ${half_x}"
               armature="${arm_x}"/>
        <joint name="ee_y" type="slide" axis="0 1 0" range="-${half_y} ${half_y}"
               armature="${arm_y}"/>
        <joint name="ee_z" type="slide" axis="0 0 1" range="-${half_z} ${half_z}"
               armature="${arm_z}"/>
        <joint name="ee_yaw" type="hinge" axis="0 0 1" range="-${half_yaw} ${half_yaw}"
               armature="${arm_yaw}" damping="0.05"/>
        <inertial pos="0 0 0" mass="0.6" diaginertia="0.002 0.002 0.002"/>
        <geom name="ee_geom" type="box" size="0.055 0.03 0.02" mass="0"/>
        <body name="handle">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
          <site name="ee_site" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="ee_x_motor" joint="ee_x" ctrlrange="-1000 1000"/>
    <motor name="ee_y_motor" joint="ee_y" ctrlrange="-1000 1000"/>
    <motor name="ee_z_motor" joint="ee_z" ctrlrange="-1000 1000"/>
    <motor name="ee_yaw_motor" joint="ee_yaw" ctrlrange="-1000 1000"/>
  </actuator>
  <sensor>
    <jointpos name="ee_x_pos" joint="ee_x"/>
    <jointvel name="ee_x_vel" joint="ee_x"/>
    <jointpos name="ee_y_pos" joint="ee_y"/>
    <jointvel name="ee_y_vel" joint="ee_y"/>
    <jointpos name="ee_z_pos" joint="ee_z"/>
    <jointvel name="ee_z_vel" joint="ee_z"/>
    <jointpos name="ee_yaw_pos" joint="ee_yaw"/>
    <jointvel name="ee_yaw_vel" joint="ee_yaw"/>
    <force name="ee_force_sensor" site="ee_site"/>
    <torque name="ee_torque_sensor" site="ee_site"/>
  </sensor>
</mujoco>

<!-- Seed 002 RehabRoby 6-DOF upper-limb exoskeleton, SPEC 1.2 (right arm).
     Axes: theta1 horizontal shoulder abduction/adduction (vertical axis), theta2 shoulder
     flexion/extension (elevation), theta3 internal/external rotation (along the upper arm),
     theta4 elbow flexion/extension, theta5 forearm pronation/supination (along the
     forearm), theta6 wrist flexion/extension.
     Zero posture: upper arm hanging (-z), forearm and hand continuing it. theta2 > 0 raises
     the arm forward; elbow flexion is theta4 < 0 (ROM -90..30 deg), bringing the forearm
     forward.
     M-bar of Table 4.1 is the axis's reflected inertia (armature; erratum E5: M6 = 1),
     B_v the viscous damping. Link masses are not in the seed (chosen: upper arm with the
     person's upper arm 2.0 kg, forearm 1.5 kg, hand 0.5 kg, COM mid-segment).
     Adjustable lengths: upper arm ${upper_arm} m (0.26-0.40), forearm ${forearm} m
     (0.20-0.30), filled in with ${timestep} by rehab_sim.core.sim. -->
<mujoco model="rehabroby">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.75 1"/>
    <joint type="hinge" solreflimit="0.004 1"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1.4">
      <geom name="column" type="cylinder" size="0.05 0.2" pos="-0.15 0 0" mass="0"/>
      <body name="link1">
        <joint name="shoulder_abduction" axis="0 0 1" range="-2.3561945 0.7853982"
               armature="17" damping="0.0139"/>
        <inertial pos="0 0 0" mass="1.0" diaginertia="0.01 0.01 0.01"/>
        <body name="link2">
          <joint name="shoulder_flexion" axis="0 -1 0" range="-2.3561945 0.7853982"
                 armature="10" damping="0.0379"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.005 0.005 0.005"/>
          <body name="upper_arm">
            <joint name="shoulder_rotation" axis="0 0 1" range="-1.5707963 1.5707963"
                   armature="48" damping="0.0029"/>
            <inertial pos="0 0 ${upper_arm_com}" mass="2.0" diaginertia="0.02 0.02 0.003"/>
            <geom name="upper_arm_geom" type="capsule" fromto="0 0 0 0 0 ${upper_arm_end}"
                  size="0.04" mass="0"/>
            <body name="forearm" pos="0 0 ${upper_arm_end}">
              <joint name="elbow" axis="0 1 0" range="-1.5707963 0.5235988" armature="2"
                     damping="0.0139"/>
              <inertial pos="0 0 ${forearm_com}" mass="0.75" diaginertia="0.008 0.008 0.001"/>
              <geom name="forearm_geom" type="capsule" fromto="0 0 0 0 0 ${forearm_end}"
                    size="0.03" mass="0"/>
              <body name="forearm_cuff" pos="0 0 ${forearm_com}">
                <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
                <site name="forearm_cuff_site" size="0.01"/>
              </body>
              <body name="forearm_roll">
                <joint name="forearm" axis="0 0 1" range="-1.5707963 1.5707963" armature="30"
                       damping="0.0014"/>
                <inertial pos="0 0 ${forearm_com}" mass="0.75" diaginertia="0.008 0.008 0.001"/>
                <body name="hand" pos="0 0 ${forearm_end}">
                  <joint name="wrist" axis="0 1 0" range="-0.8726646 1.3788101" armature="1"
                         damping="0.0011"/>
                  <inertial pos="0 0 -0.04" mass="0.5" diaginertia="0.001 0.001 0.0005"/>
                  <geom name="hand_geom" type="box" size="0.04 0.015 0.05" pos="0 0 -0.05"
                        mass="0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_abduction_motor" joint="shoulder_abduction" ctrlrange="-34.9 34.9"
           forcerange="-34.9 34.9"/>
    <motor name="shoulder_flexion_motor" joint="shoulder_flexion" ctrlrange="-23.35 23.35"
           forcerange="-23.35 23.35"/>
    <motor name="shoulder_rotation_motor" joint="shoulder_rotation"
           ctrlrange="-90.44 90.44" forcerange="-90.44 90.44"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-34.9 34.9" forcerange="-34.9 34.9"/>
    <motor name="forearm_motor" joint="forearm" ctrlrange="-53.4 53.4"
           forcerange="-53.4 53.4"/>
    <motor name="wrist_motor" joint="wrist" ctrlrange="-8.5 8.5" forcerange="-8.5 8.5"/>
  </actuator>
  <sensor>
    <jointpos name="shoulder_abduction_pos" joint="shoulder_abduction"/>
    <jointvel name="shoulder_abduction_vel" joint="shoulder_abduction"/>
    <actuatorfrc name="shoulder_abduction_frc" actuator="shoulder_abduction_motor"/>
    <jointpos name="shoulder_flexion_pos" joint="shoulder_flexion"/>
    <jointvel name="shoulder_flexion_vel" joint="shoulder_flexion"/>
    <actuatorfrc name="shoulder_flexion_frc" actuator="shoulder_flexion_motor"/>
    <jointpos name="shoulder_rotation_pos" joint="shoulder_rotation"/>
    <jointvel name="shoulder_rotation_vel" joint="shoulder_rotation"/>
    <actuatorfrc name="shoulder_rotation_frc" actuator="shoulder_rotation_motor"/>
    <jointpos name="elbow_pos" joint="elbow"/>
    <jointvel name="elbow_vel" joint="elbow"/>
    <actuatorfrc name="elbow_frc" actuator="elbow_motor"/>
    <jointpos name="forearm_pos" joint="forearm"/>
    <jointvel name="forearm_vel" joint="forearm"/>
    <actuatorfrc name="forearm_frc" actuator="forearm_motor"/>
    <jointpos name="wrist_pos" joint="wrist"/>
    <jointvel name="wrist_vel" joint="wrist"/>
    <actuatorfrc name="wrist_frc" actuator="wrist_motor"/>
    <force name="forearm_cuff_force" site="forearm_cuff_site"/>
  </sensor>
</mujoco>

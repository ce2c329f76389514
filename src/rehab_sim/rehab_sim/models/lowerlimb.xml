<!-- Seed 004 seated lower-limb exoskeleton, SPEC 1.6 (sagittal plane, x forward, z up).
     hip = 0: thigh horizontal forward, hip > 0 raises it (flexion, 0..45 deg);
     knee = 0: shank in line with the thigh, knee > 0 bends it down (flexion, 0..110 deg);
     ankle = 0: foot perpendicular to the shank, ankle > 0 plantarflexion (toes towards the
     shank direction), -20 deg = 20 deg dorsiflexion.
     Reflected motor inertia as armature (hip 57.76:1 0.137, knee 15:1 9.27e-3, ankle 15:1
     4.93e-3 kg m^2). Segment inertia about the proximal joint interpolated in length from
     the seed's ranges (thigh 0.141-0.258, shank 0.140-0.259, foot 0.006-0.007 kg m^2);
     masses from a uniform-rod reading m = 3 I / L^2 (COM mid-segment). Hip counterbalance
     12 kg at 0.2 m behind the hip along the thigh (lever chosen). Damping chosen: hip 0.5,
     knee 0.2, ankle 0.1 N m s/rad. Lengths thigh ${thigh}, shank ${shank}, foot ${foot} m
     and ${timestep} are filled in by rehab_sim.core.sim. -->
<mujoco model="lowerlimb">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="${timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.65 0.65 0.6 1"/>
    <joint type="hinge" solreflimit="0.004 1"/>
  </default>
  <worldbody>
    <body name="seat" pos="0 0 0.8">
      <geom name="seat_geom" type="box" size="0.2 0.2 0.02" pos="-0.1 0 -0.05" mass="0"/>
      <body name="thigh">
        <joint name="hip" axis="0 -1 0" range="0 0.7853982" armature="0.137" damping="0.5"/>
        <inertial pos="${thigh_com} 0 0" mass="${thigh_mass}"
                  diaginertia="${thigh_ixx} ${thigh_icom} ${thigh_icom}"/>
        <geom name="thigh_geom" type="capsule" fromto="0 0 0 ${thigh} 0 0" size="0.06"
              mass="0"/>
        <body name="counterbalance" pos="-0.2 0 0">
          <inertial pos="0 0 0" mass="12" diaginertia="0.01 0.01 0.01"/>
          <geom name="counterbalance_geom" type="box" size="0.04 0.06 0.06" mass="0"/>
        </body>
        <body name="shank" pos="${thigh} 0 0">
          <joint name="knee" axis="0 1 0" range="0 1.9198622" armature="0.00927"
                 damping="0.2"/>
          <inertial pos="${shank_com} 0 0" mass="${shank_mass}"
                    diaginertia="${shank_ixx} ${shank_icom} ${shank_icom}"/>
          <geom name="shank_geom" type="capsule" fromto="0 0 0 ${shank} 0 0" size="0.045"
                mass="0"/>
          <body name="foot" pos="${shank} 0 0">
            <joint name="ankle" axis="0 1 0" range="-0.3490659 0.7853982" armature="0.00493"
                   damping="0.1"/>
            <inertial pos="0 0 ${foot_com}" mass="${foot_mass}"
                      diaginertia="${foot_icom} ${foot_icom} ${foot_izz}"/>
            <geom name="foot_geom" type="box" size="0.05 0.04 ${foot_com}"
                  pos="0 0 ${foot_com}" mass="0"/>
            <site name="foot_site" pos="0 0 ${foot}" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_motor" joint="hip" ctrlrange="-50 50" forcerange="-50 50"/>
    <motor name="knee_motor" joint="knee" ctrlrange="-20 20" forcerange="-20 20"/>
    <motor name="ankle_motor" joint="ankle" ctrlrange="-10 10" forcerange="-10 10"/>
  </actuator>
  <sensor>
    <jointpos name="hip_pos" joint="hip"/>
    <jointvel name="hip_vel" joint="hip"/>
    <actuatorfrc name="hip_frc" actuator="hip_motor"/>
    <jointpos name="knee_pos" joint="knee"/>
    <jointvel name="knee_vel" joint="knee"/>
    <actuatorfrc name="knee_frc" actuator="knee_motor"/>
    <jointpos name="ankle_pos" joint="ankle"/>
    <jointvel name="ankle_vel" joint="ankle"/>
    <actuatorfrc name="ankle_frc" actuator="ankle_motor"/>
    <framepos name="foot_pos" objtype="site" objname="foot_site"/>
  </sensor>
</mujoco>

# Hardware description of RehabRoby (seed 002) on CANopen (docs/hardware.md explains every
# key). Six servo drives and one analogue I/O node for the two forearm press sensors on one
# 1 Mbit/s bus. At 500 Hz the cycle takes 82 % of the bus worst case, so the velocity is
# derived from the position (no TPDO2); a lab that needs more puts the drives on two buses.
# Gear ratio x torque constant reproduces K_tr of seed 002 Table 4.1 at each joint.
robot: rehabroby
bus:
  interface: rehab_local
  channel: rehabroby
  bitrate: 1000000
velocity_source: position
sync:
  pdo_timeout: 0.9
  late_pdo_limit: 25          # 50 ms at 500 Hz
heartbeat:
  producer_ms: 20
  consumer_ms: 100
drive_rpdo_timeout_ms: 200
joints:
  - {name: shoulder_abduction, node_id: 1, eds: rehab_servo.eds, gear_ratio: 100.0,
     rated_torque: 0.349, torque_constant: 0.0396, encoder_counts: 4096, direction: 1,
     zero_offset: 0, brake: true}
  - {name: shoulder_flexion, node_id: 2, eds: rehab_servo.eds, gear_ratio: 100.0,
     rated_torque: 0.2335, torque_constant: 0.0277, encoder_counts: 4096, direction: 1,
     zero_offset: 0, brake: true}
  - {name: shoulder_rotation, node_id: 3, eds: rehab_servo.eds, gear_ratio: 160.0,
     rated_torque: 0.56525, torque_constant: 0.100415, encoder_counts: 4096, direction: 1,
     zero_offset: 0, brake: true}
  - {name: elbow, node_id: 4, eds: rehab_servo.eds, gear_ratio: 50.0,
     rated_torque: 0.698, torque_constant: 0.0396, encoder_counts: 4096, direction: -1,
     zero_offset: 0, brake: true}
  - {name: forearm, node_id: 5, eds: rehab_servo.eds, gear_ratio: 160.0,
     rated_torque: 0.33375, torque_constant: 0.10445, encoder_counts: 4096, direction: 1,
     zero_offset: 0, brake: true}
  - {name: wrist, node_id: 6, eds: rehab_servo.eds, gear_ratio: 50.0,
     rated_torque: 0.17, torque_constant: 0.0518, encoder_counts: 4096, direction: 1,
     zero_offset: 0, brake: true}
sensors:
  - {name: elbow_force, source: io_node, node_id: 32, eds: rehab_io.eds, channel: 1,
     scale: 0.01, offset: 0, joint: elbow, lever_arm: 0.125}      # forearm / 2
  - {name: shoulder_force, source: io_node, node_id: 32, eds: rehab_io.eds, channel: 2,
     scale: 0.01, offset: 0, joint: shoulder_flexion, lever_arm: 0.30}   # upper arm

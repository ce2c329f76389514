# The elbow description of rehab_sim/canopen/config/elbow.yaml for the fault tests, run at a
# 50 Hz SYNC, with rule times wide enough that a loaded CI machine does not fault the graph
# before an injection. EDS files are found in the package (eds_dirs).
robot: elbow
bus:
  interface: rehab_local      # python-can interface: socketcan, pcan, kvaser, ...; rehab_local
  channel: elbow              # is the emulated bus between processes on this machine
  bitrate: 1000000
velocity_source: tpdo2        # the drive's velocity actual value 0x606C in TPDO2
sync:
  pdo_timeout: 0.9            # 18 ms window of a 20 ms (50 Hz) SYNC
  late_pdo_limit: 15          # 300 ms at 50 Hz
heartbeat:
  producer_ms: 20             # written to each node's 0x1017
  consumer_ms: 300            # no heartbeat for 300 ms -> fault (a loaded CI machine)
drive_rpdo_timeout_ms: 1000   # the drive faults by itself without set-points (emulator 0x2F10)
joints:
  - name: elbow
    node_id: 1
    eds: rehab_servo.eds
    gear_ratio: 20.0          # motor revolutions per joint revolution
    rated_torque: 0.06        # motor rated torque 0x6076, N*m: 20 x 0.06 = 1.2 N*m at the joint
    torque_constant: 0.0302   # motor N*m/A
    encoder_counts: 4096      # counts per motor revolution (1024 lines, x4)
    direction: 1              # motor positive = flexion
    zero_offset: 0            # counts at theta = 0 (forearm hanging)
    limits: {lower: 0.0, upper: 2.09, effort: 1.2, velocity: 4.0}
    brake: true
    hold_velocity: 0.5        # rad/s, profile velocity of the position hold (brake-less)
sensors:
  - name: load_cell           # f_e at the tip of link 2l (seed 000)
    source: io_node
    node_id: 32
    eds: rehab_io.eds
    channel: 1                # analogue input 0x6401:01
    scale: 0.005              # N per count (+-163 N over INT16)
    offset: 0
    joint: elbow
    lever_arm: 0.3            # m: interaction = 2 l f_e

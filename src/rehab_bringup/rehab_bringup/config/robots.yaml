# Session defaults per robot. Joint limits, effort limits and model files are NOT repeated
# here: they live in rehab_sim.core.robots (one home for every number) and the supervisor
# and the simulator read them from there.
#
#   control_rate        Hz, rate of robot_state / effort_command in a session; must divide
#                       the robot's physics rate (rehab_sim.core.robots physics_dt).
#   default_controller  controller_node `controller` when a protocol names none.
#   gains               controller gains (rehab_control.core config fields), merged under a
#                       protocol's own gains when it uses the default controller.
#   design              gain design procedures run at load time (rehab_control.core.design):
#                       pole_placement {zeta, time_constant}, exp_gains {slope, max_error,
#                       max_torque}.
#   limits_margin       rad | m: how far beyond a joint's limit (rehab_sim.core.robots) the
#                       supervisor tolerates the position before it latches the e-stop
#                       (supervisor_node position_margin).
elbow:
  description: 1-DOF elbow rotary impedance actuator (seed 000)
  control_rate: 1000
  default_controller: free_regressor
  gains: {imp_inertia: [1.0], imp_damping: [4.0], imp_stiffness: [1.0], feedback_gain: [100.0]}
  limits_margin: 0.05
rehabroby:
  description: RehabRoby 6-DOF upper-limb exoskeleton (seed 002)
  control_rate: 500
  default_controller: admittance_dob
  gains: {}
  design: {pole_placement: {zeta: 0.7071067811865476, time_constant: 0.4}}
  limits_margin: 0.05
finger:
  description: FINGER, two 1-DOF finger curl mechanisms (seed 003 ch. 2-3)
  control_rate: 1000
  default_controller: rbf_aan
  gains: {}
  limits_margin: 0.005
planar_arm:
  description: 2-DOF planar arm with an end-effector robot at the hand (seed 003 ch. 5)
  control_rate: 1000
  default_controller: internal_model
  gains: {}
  limits_margin: 0.05
parallel4:
  description: 4-DOF parallel (delta-like) arm robot (seed 003 ch. 4)
  control_rate: 1000
  default_controller: pid
  gains: {}
  limits_margin: 0.05
lowerlimb:
  description: seated 3-DOF lower-limb exoskeleton, hip / knee / ankle (seed 004)
  control_rate: 500
  default_controller: exp_impedance
  gains: {kd: [2.0, 2.0, 2.0], effort_limit: [50.0, 20.0, 10.0]}
  design: {exp_gains: {slope: [100.0, 100.0, 100.0], max_error: [0.05, 0.05, 0.05],
                       max_torque: [50.0, 20.0, 10.0]}}
  limits_margin: 0.05

# Drive the axis by topic in real time: `ehservo setpoint 0.5` from another terminal.
experiment:
  name: setpoint_realtime
  mode: realtime
  duration: 30.0                       # wall/plant time [s]
  step: 0.001
  controller: smc_plus
  profile: setpoint
  record: true
  overrides:                           # real-time priority where permitted (else a warning)
    plant_node: {node.sched_priority: 50}
    controller_node: {node.sched_priority: 50}
    command_node: {node.sched_priority: 40}

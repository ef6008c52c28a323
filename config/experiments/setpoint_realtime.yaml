# Drive the axis by topic in real time: `ehservo setpoint 0.5` from another terminal.
experiment:
  name: setpoint_realtime
  mode: realtime
  duration: 30.0                       # wall/plant time [s]
  step: 0.001
  controller: smc_plus
  profile: setpoint
  record: true

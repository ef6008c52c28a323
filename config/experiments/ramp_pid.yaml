# Seed sec. 5.2 / Table 5: 0.001 deg/s ramp (low-speed tracking), pid.
experiment:
  name: ramp_pid
  mode: lockstep
  duration: 2.0                        # plant time [s]
  step: 0.001
  controller: pid
  profile: ramp
  signal:
    rate: 1.7453292519943296e-05       # 0.001 deg/s [rad/s]
  record: true

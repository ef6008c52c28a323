# Seed sec. 5.2 / Table 5: 0.001 deg/s ramp (low-speed tracking), smc_paper.
experiment:
  name: ramp_smc_paper
  mode: lockstep
  duration: 2.0                        # plant time [s]
  step: 0.001
  controller: smc_paper
  profile: ramp
  signal:
    rate: 1.7453292519943296e-05       # 0.001 deg/s [rad/s]
  record: true

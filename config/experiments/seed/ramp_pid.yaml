# The seed's machine (docs/seed_machine.md): seed Table 5, 0.001 deg/s ramp, pid, on the
# calibrated seed plant at its fitted period. Run: ehservo run config/experiments/seed/ramp_pid.yaml
experiment:
  name: seed_ramp_pid
  mode: lockstep
  duration: 2.0                        # plant time [s]
  step: 0.0001                         # the seed plant's fitted period (config/plant_seed.yaml)
  controller: pid
  profile: ramp
  signal:
    rate: 1.7453292519943296e-05       # 0.001 deg/s [rad/s]
  record: true
  params:
    plant: config/plant_seed.yaml
    controller: config/controller_seed.yaml

# The seed's machine (docs/seed_machine.md): seed Table 4, 1 deg sine at 16 Hz, smc_paper, on the
# calibrated seed plant at its fitted period. Run: ehservo run config/experiments/seed/sine_16hz_smc_paper.yaml
experiment:
  name: seed_sine_16hz_smc_paper
  mode: lockstep
  duration: 1.0                        # plant time [s] (10,000 steps)
  step: 0.0001                         # the seed plant's fitted period (config/plant_seed.yaml)
  controller: smc_paper
  profile: sine
  signal:
    amplitude: 0.017453292519943295    # 1 deg [rad]
    frequency: 16.0                  # [Hz]
    fade_in: 3.0                       # periods: start from rest smoothly (not in the seed)
  record: true
  params:
    plant: config/plant_seed.yaml
    controller: config/controller_seed.yaml

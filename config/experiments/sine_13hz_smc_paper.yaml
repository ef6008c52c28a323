# Seed sec. 5.2 / Table 4: 1 deg sine at 13 Hz, smc_paper. Run: ehservo run config/experiments/sine_13hz_smc_paper.yaml
experiment:
  name: sine_13hz_smc_paper
  mode: lockstep
  duration: 1.5                        # plant time [s]
  step: 0.001                          # 1 kHz control
  controller: smc_paper
  profile: sine
  signal:
    amplitude: 0.017453292519943295    # 1 deg [rad]
    frequency: 13.0                  # [Hz]
    fade_in: 3.0                       # periods: start from rest smoothly (not in the seed)
  record: true

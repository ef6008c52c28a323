# Seed sec. 5.2 / Table 4: 1 deg sine at 14 Hz, smc_plus. Run: ehservo run config/experiments/sine_14hz_smc_plus.yaml
experiment:
  name: sine_14hz_smc_plus
  mode: lockstep
  duration: 1.5                        # plant time [s]
  step: 0.001                          # 1 kHz control
  controller: smc_plus
  profile: sine
  signal:
    amplitude: 0.017453292519943295    # 1 deg [rad]
    frequency: 14.0                  # [Hz]
    fade_in: 3.0                       # periods: start from rest smoothly (not in the seed)
  record: true

# Seed sec. 5.2 / Table 4: 1 deg sine at 15 Hz, pid. Run: ehservo run config/experiments/sine_15hz_pid.yaml
experiment:
  name: sine_15hz_pid
  mode: lockstep
  duration: 1.5                        # plant time [s]
  step: 0.001                          # 1 kHz control
  controller: pid
  profile: sine
  signal:
    amplitude: 0.017453292519943295    # 1 deg [rad]
    frequency: 15.0                  # [Hz]
    fade_in: 3.0                       # periods: start from rest smoothly (not in the seed)
  record: true

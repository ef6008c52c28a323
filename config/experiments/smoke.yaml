# A short lockstep run of the whole stack (tests and quick checks).
experiment:
  name: smoke
  mode: lockstep
  duration: 0.2
  step: 0.001
  controller: pid
  profile: sine
  signal:
    amplitude: 0.017453292519943295
    frequency: 13.0
  record: true

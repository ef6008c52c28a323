# The seed's machine (docs/seed_machine.md): reference physics, linearised orifice
# (seed eq. 1, 27), b, valve lag and period fitted to the seed Table 4 PID row.
# Written by: ehservo calibrate-seed --out-yaml config/plant_seed.yaml
# b = 1456.82 rad/(s^3 V), valve lag 2 z/w = 0.000582161 s, period 0.0001 s, cost 1.149
plant_node:
  ros__parameters:
    hydraulics:
      supply_pressure: 1000000000.0
      rated_flow: 9.660917830792959e-05
      rated_pressure_drop: 7000000.0
      rated_current: 0.01
      valve_natural_frequency: 2404.834232393852
      valve_damping: 0.7
      amplifier_gain: 0.00010797867968933578
      command_limit: 10.0
      displacement: 5.0e-05
      oil_volume: 0.0004
      bulk_modulus: 700000000.0
      leakage: 4.238e-12
      inertia: 2.9955
      viscous_damping: 1.0
    friction:
      k1: 24.26
      k2: -12.77
      k3: -468.3
      k4: 24.55
      k5: 12.34
      k6: 0.3057
    load:
      constant: 0.0
      sine_amplitude: 0.0
      sine_frequency: 0.0
    sensors:
      angle_counts_per_rev: 16777216
      angle_noise_std: 0.0
      speed_noise_std: 0.0
      torque_noise_std: 0.0
      delay_steps: 0
      seed: 0
    integrator:
      step: 0.0001
      substeps: 1
      method: hybrid
      friction_resolution: 0.4
    node:
      mode: lockstep
      joint_name: axis
      command_topic: /valve_command
      state_topic: /joint_states
      stop_time: 0.0

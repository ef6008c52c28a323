# Table 2's range plus 0.001..0.01 deg/s, where the Stribeck rate k3 is seen (the ramp's speed).
# Friction experiment (seed sec. 3.2, Table 2): the command generator holds the motor at
# constant speeds, both directions; at steady speed the hydraulic torque on /joint_states
# (effort = D_m p_L) is B_m omega + T_f (seed eq. 9 takes it all as T_f).
# speeds [deg/s]: 0.001, 0.002, 0.005, 0.01, 0.03, 0.06, 0.11, 0.2, 0.4, 0.55, 0.7, 1, -0.001, -0.002, -0.005, -0.01, -0.03, -0.06, -0.11, -0.2, -0.4, -0.55, -0.7, -1
# Run: ehservo run config/experiments/friction_lowspeed.yaml
#      ehservo identify --bags runs/latest --compare
experiment:
  name: friction_lowspeed
  mode: lockstep
  duration: 29.3                       # plant time [s]: 24 stairs of 1 + 0.2 s, back to rest
  step: 0.001
  controller: smc_plus                 # strongest feedback: holds each speed within 1e-5 (offline)
  profile: speed_stairs
  signal:
    speeds:                            # [rad/s]
      - 1.7453292519943296e-05  # 0.001 deg/s
      - 3.490658503988659e-05  # 0.002 deg/s
      - 8.726646259971648e-05  # 0.005 deg/s
      - 0.00017453292519943296  # 0.01 deg/s
      - 0.0005235987755982988  # 0.03 deg/s
      - 0.0010471975511965976  # 0.06 deg/s
      - 0.0019198621771937625  # 0.11 deg/s
      - 0.003490658503988659  # 0.2 deg/s
      - 0.006981317007977318  # 0.4 deg/s
      - 0.009599310885968814  # 0.55 deg/s
      - 0.012217304763960306  # 0.7 deg/s
      - 0.017453292519943295  # 1 deg/s
      - -1.7453292519943296e-05  # -0.001 deg/s
      - -3.490658503988659e-05  # -0.002 deg/s
      - -8.726646259971648e-05  # -0.005 deg/s
      - -0.00017453292519943296  # -0.01 deg/s
      - -0.0005235987755982988  # -0.03 deg/s
      - -0.0010471975511965976  # -0.06 deg/s
      - -0.0019198621771937625  # -0.11 deg/s
      - -0.003490658503988659  # -0.2 deg/s
      - -0.006981317007977318  # -0.4 deg/s
      - -0.009599310885968814  # -0.55 deg/s
      - -0.012217304763960306  # -0.7 deg/s
      - -0.017453292519943295  # -1 deg/s
    dwell: 1.0                         # [s] at each speed (the second half is averaged)
    transition: 0.2                    # [s] per speed change (C3 smooth step)
  record: true

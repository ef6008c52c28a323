# Ten speeds over Table 2's range (0.027..1 deg/s).
# Friction experiment (seed sec. 3.2, Table 2): the command generator holds the motor at
# constant speeds, both directions; at steady speed the hydraulic torque on /joint_states
# (effort = D_m p_L) is B_m omega + T_f (seed eq. 9 takes it all as T_f).
# speeds [deg/s]: 0.03, 0.06, 0.09, 0.11, 0.2, 0.4, 0.55, 0.7, 0.85, 1, -0.03, -0.06, -0.09, -0.11, -0.2, -0.4, -0.55, -0.7, -0.85, -1
# Run: ehservo run config/experiments/friction_table2.yaml
#      ehservo identify --bags runs/latest --compare
experiment:
  name: friction_table2
  mode: lockstep
  duration: 24.5                       # plant time [s]: 20 stairs of 1 + 0.2 s, back to rest
  step: 0.001
  controller: smc_plus                 # strongest feedback: holds each speed within 1e-5 (offline)
  profile: speed_stairs
  signal:
    speeds:                            # [rad/s]
      - 0.0005235987755982988  # 0.03 deg/s
      - 0.0010471975511965976  # 0.06 deg/s
      - 0.0015707963267948964  # 0.09 deg/s
      - 0.0019198621771937625  # 0.11 deg/s
      - 0.003490658503988659  # 0.2 deg/s
      - 0.006981317007977318  # 0.4 deg/s
      - 0.009599310885968814  # 0.55 deg/s
      - 0.012217304763960306  # 0.7 deg/s
      - 0.014835298641951801  # 0.85 deg/s
      - 0.017453292519943295  # 1 deg/s
      - -0.0005235987755982988  # -0.03 deg/s
      - -0.0010471975511965976  # -0.06 deg/s
      - -0.0015707963267948964  # -0.09 deg/s
      - -0.0019198621771937625  # -0.11 deg/s
      - -0.003490658503988659  # -0.2 deg/s
      - -0.006981317007977318  # -0.4 deg/s
      - -0.009599310885968814  # -0.55 deg/s
      - -0.012217304763960306  # -0.7 deg/s
      - -0.014835298641951801  # -0.85 deg/s
      - -0.017453292519943295  # -1 deg/s
    dwell: 1.0                         # [s] at each speed (the second half is averaged)
    transition: 0.2                    # [s] per speed change (C3 smooth step)
  record: true

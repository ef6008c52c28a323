# Three speeds, short dwell: the end-to-end test of the experiment through the stack.
# Friction experiment (seed sec. 3.2, Table 2): the command generator holds the motor at
# constant speeds, both directions; at steady speed the hydraulic torque on /joint_states
# (effort = D_m p_L) is B_m omega + T_f (seed eq. 9 takes it all as T_f).
# speeds [deg/s]: 0.03, 0.2, 1, -0.03, -0.2, -1
# Run: ehservo run config/experiments/friction_quick.yaml
#      ehservo identify --bags runs/latest --compare
experiment:
  name: friction_quick
  mode: lockstep
  duration: 6.5                       # plant time [s]: 6 stairs of 0.8 + 0.2 s, back to rest
  step: 0.001
  controller: smc_plus                 # strongest feedback: holds each speed within 1e-5 (offline)
  profile: speed_stairs
  signal:
    speeds:                            # [rad/s]
      - 0.0005235987755982988  # 0.03 deg/s
      - 0.003490658503988659  # 0.2 deg/s
      - 0.017453292519943295  # 1 deg/s
      - -0.0005235987755982988  # -0.03 deg/s
      - -0.003490658503988659  # -0.2 deg/s
      - -0.017453292519943295  # -1 deg/s
    dwell: 0.8                         # [s] at each speed (the second half is averaged)
    transition: 0.2                    # [s] per speed change (C3 smooth step)
  record: true

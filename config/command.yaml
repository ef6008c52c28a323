# The reference generator (command_node). Load with:
#   ros2 run ehservo_ros command_node --ros-args --params-file config/command.yaml
# profile: a core signal (ramp, sine, step, chirp, multisine, speed_stairs, constant) or
# setpoint (targets on /setpoint, std_msgs/Float64 [rad], shaped within the setpoint limits).
# Each signal's parameters live in the group of its name; SI units (rad, rad/s, Hz, s).
command_node:
  ros__parameters:
    profile: sine
    sine:
      amplitude: 0.017453292519943295  # 1 deg [rad]
      frequency: 13.0                  # [Hz]
    ramp:
      rate: 1.7453292519943296e-05     # 0.001 deg/s [rad/s] (seed low-speed experiment)
    setpoint:
      max_speed: 1.0                   # [rad/s]
      max_accel: 20.0                  # [rad/s^2]
      max_jerk: 1000.0                 # [rad/s^3]
      initial: 0.0                     # [rad]
    node:
      mode: lockstep                   # lockstep | realtime
      step: 0.001                      # reference period = plant step [s]
      lookahead: 50                    # lockstep: references ahead of /clock (>= plant clock_every)
      preview: taylor                  # taylor (exact jerk) | sampled
      position_only: false             # true: positions only, as a flight-sim host sends
      batch: 10                        # realtime: one message every 10 periods (1: every period)
      batch_span: 30                   # realtime: with the references of the next 30 periods
      reference_topic: /reference
      setpoint_topic: /setpoint
      sched_priority: 0                # SCHED_FIFO priority of the process (0: normal)
      sched_slice_us: 0.0              # normal priority: time-sharing slice [us] (0: kernel default)

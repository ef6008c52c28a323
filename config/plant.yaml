# The reference plant (shared/reference-plant.md sec. 1 and 4), SI units throughout.
# Load with: ros2 run ehservo_ros plant_node --ros-args --params-file config/plant.yaml
plant_node:
  ros__parameters:
    hydraulics:
      supply_pressure: 21.0e+6          # P_s [Pa]
      rated_flow: 6.666666666666666e-4 # Q_n [m^3/s] (40 L/min at dp_n, full opening)
      rated_pressure_drop: 7.0e+6       # dp_n [Pa]
      rated_current: 0.010             # i_n [A]
      valve_natural_frequency: 1250.0  # w_sv [rad/s]
      valve_damping: 0.7               # z_sv [-]
      amplifier_gain: 1.0e-3           # K_a [A/V]
      command_limit: 10.0              # u_max [V]
      displacement: 5.0e-5             # D_m [m^3/rad]
      oil_volume: 4.0e-4               # V_t [m^3]
      bulk_modulus: 7.0e+8              # beta_e [Pa]
      leakage: 4.238e-12               # C_tm [m^3/(s*Pa)]
      inertia: 2.9955                  # J_t [kg*m^2]
      viscous_damping: 1.0             # B_m [N*m*s/rad]
      relief_ratio: 1.1                # cross-port relief cracking p_cr = 1.1 P_s (0: none);
                                       # the over-pressure trip (safety.max_pressure: 0) follows it
      relief_flow_gain: 4.0e-10         # relief flow per Pa above p_cr [m^3/(s*Pa)] (24 L/min/MPa)
    friction:                          # seed eq. 8, Table 1; speed argument in deg/s
      k1: 24.26
      k2: -12.77
      k3: -468.3
      k4: 24.55
      k5: 12.34
      k6: 0.3057
    load:
      constant: 0.0                    # [N*m]
      sine_amplitude: 0.0              # T_L0 [N*m]
      sine_frequency: 0.0              # f_L [Hz]
    sensors:
      angle_counts_per_rev: 16777216   # 2^24
      angle_noise_std: 0.0             # [rad]
      speed_noise_std: 0.0             # [rad/s]
      torque_noise_std: 0.0            # [N*m]
      delay_steps: 0
      seed: 0
    integrator:
      step: 0.001                      # plant step = control period [s]
      substeps: 5                      # inner steps per plant step away from friction zone
      method: hybrid                   # hybrid (exact valve, RK4, implicit friction) | rk4
      friction_resolution: 0.4         # max relative speed change per inner step near 0
    node:                              # plant_node only (not the physics): see docs/nodes.md
      mode: lockstep                   # lockstep (plant owns /clock) | realtime
      joint_name: axis
      command_topic: /valve_command    # std_msgs/Float64 [V]
      state_topic: /joint_states       # sensor_msgs/JointState
      stop_time: 0.0                   # plant time to stop at [s]; 0 runs forever
      realtime_take: callback          # real time: step when the answer comes (callback) | poll
      lockstep:
        clock_every: 10                # /clock at every 10th step (each wakes every sim-time node)
      sched_priority: 0                # SCHED_FIFO priority (0: normal scheduling); docs/nodes.md
      sched_slice_us: 0.0              # normal priority: time-sharing slice [us] (0: kernel default)

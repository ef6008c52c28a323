# Controller defaults (ehservo_ros.core.controllers.ControllerConfig); SI units.
# Load with: ros2 run ehservo_ros controller_node --ros-args --params-file config/controller.yaml
# `kind` selects the controller; each kind reads only its own group.
controller_node:
  ros__parameters:
    kind: smc_plus                 # controller kind
    pid:                            # paper PID baseline
      kp: 410.0                    # proportional gain P [V/rad]
      ki: 30.0                     # integral gain I [V/(rad*s)]
      kd: 18.5                     # derivative gain D [V*s/rad]
      derivative_source: difference # 'difference' of e or 'speed' (r' - speed)
      derivative_filter: 0.0005    # derivative low-pass time constant [s]
      integral_limit: 10.0         # anti-windup: bound on the integral term ki*int(e) [V]
      friction_feedforward: false  # add the friction feed-forward
    pid_ff:                         # PID with velocity/acceleration feed-forward
      kp: 5.0                      # proportional gain P [V/rad]
      ki: 5.0                      # integral gain I [V/(rad*s)]
      kd: 0.2                      # derivative gain D [V*s/rad]
      derivative_source: speed     # 'difference' of e or 'speed' (r' - speed)
      derivative_filter: 0.0       # derivative low-pass time constant [s]
      integral_limit: 10.0         # anti-windup: bound on the integral term ki*int(e) [V]
      friction_feedforward: true   # add the friction feed-forward
      velocity_ff_scale: 1.0       # scale on the model velocity gain wh^2/b
      acceleration_ff_scale: 1.0   # scale on the model acceleration gain 2 xi_h wh/b
      jerk_ff_scale: 1.0           # scale on the model jerk gain 1/b
    pid_tuned:                      # PID tuned by `ehservo tune-pid` (reference plant)
      kp: 10.0                     # proportional gain P [V/rad]
      ki: 30.0                     # integral gain I [V/(rad*s)]
      kd: 0.1412537544622754      # derivative gain D [V*s/rad]
      derivative_source: speed     # 'difference' of e or 'speed' (r' - speed)
      derivative_filter: 0.0       # derivative low-pass time constant [s]
      integral_limit: 10.0         # anti-windup: bound on the integral term ki*int(e) [V]
      friction_feedforward: true   # add the friction feed-forward
    smc_paper:                      # paper-faithful SMC (seed eq. 31)
      c1: 80.0                     # sliding surface gain c1 (seed eq. 28) [1/s^2]
      c2: 60.0                     # sliding surface gain c2 (seed eq. 28) [1/s]
      k1: 30.0                     # power reaching gain k1 (seed eq. 21)
      k2: 10.0                     # variable-speed reaching gain k2 (seed eq. 21) [rad/s^3]
      alpha: 1.1                   # reaching exponent (eq. 21: > 1; eq. 26 needs < 1)
      switching_state: angle       # x in k2 |x|/(|x|+1): 'angle' (x1) or 'error'
      switching: sign              # 'sign' (sgn s) or 'saturation' (sat(s/phi))
      boundary_layer: 1.0          # boundary-layer width phi of sat(s/phi) [rad/s^2]
      reaching_clamp: 0.0          # bound on |s| in k1 |s|^alpha, 0: none
      friction_feedforward: true   # add the friction feed-forward (seed Fig. 5)
      orifice_compensation: false  # divide by sqrt((P_s - sign(Q) p_L)/P_s)
      valve_compensation: false    # lead the feed-forward by the valve lag 2 z_sv / w_sv
      zoh_lead: false              # lead the feed-forward by dt/2 (ZOH)
    smc_plus:                       # composite+ SMC
      c1: 40000.0                  # sliding surface gain c1 (seed eq. 28) [1/s^2]
      c2: 400.0                    # sliding surface gain c2 (seed eq. 28) [1/s]
      k1: 300.0                    # power reaching gain k1 (seed eq. 21)
      k2: 10.0                     # variable-speed reaching gain k2 (seed eq. 21) [rad/s^3]
      alpha: 1.1                   # reaching exponent (eq. 21: > 1; eq. 26 needs < 1)
      switching_state: error       # x in k2 |x|/(|x|+1): 'angle' (x1) or 'error'
      switching: saturation        # 'sign' (sgn s) or 'saturation' (sat(s/phi))
      boundary_layer: 1.0          # boundary-layer width phi of sat(s/phi) [rad/s^2]
      reaching_clamp: 100.0        # bound on |s| in k1 |s|^alpha, 0: none
      friction_feedforward: true   # add the friction feed-forward (seed Fig. 5)
      orifice_compensation: true   # divide by sqrt((P_s - sign(Q) p_L)/P_s)
      valve_compensation: true     # lead the feed-forward by the valve lag 2 z_sv / w_sv
      zoh_lead: false              # lead the feed-forward by dt/2 (ZOH)
    friction_ff:                    # friction feed-forward
      speed_source: reference      # T_f evaluated at 'reference' or 'measured' speed
      rate_term: true              # flow that builds the friction pressure
    estimator:                      # acceleration estimate
      friction_model: true         # x3 = (D_m p_L - B w - T_f(w)) / J

# Friction model of seed eq. 8 (speed argument in deg/s, torque N*m), identified by
# `ehservo identify` from /work/shared/data/friction_table2.csv: method ga+lsq, runs 10, seed 0, 9 points.
# fit: RMSE 0.0254 N*m, max |error| 0.0600 N*m; seed Table 1 on the same points: RMSE 0.0330, max 0.0626 N*m.
controller_node:
  ros__parameters:
    friction:
      k1: 0.8462568988417701
      k2: -39.0791124199753
      k3: -5.63034706194574
      k4: 24.637825047522824
      k5: 706.6491005710717
      k6: 0.20144408338764208

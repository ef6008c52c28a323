# Friction model of seed eq. 8 (speed argument in deg/s, torque N*m), identified by
# `ehservo identify` from /work/shared/data/friction_table2.csv: method ga+lsq, runs 10, seed 0, 9 points.
# fit: RMSE 0.0254 N*m, max |error| 0.0600 N*m; seed Table 1 on the same points: RMSE 0.0330, max 0.0626 N*m.
controller_node:
  ros__parameters:
    friction:
      k1: 0.8462569489004064
      k2: -39.07910393561578
      k3: -5.630347843231799
      k4: 24.637825009498464
      k5: 740.0527523231898
      k6: 0.20144413262809516

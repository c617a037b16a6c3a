# fpid tune from PS-5 (RMSE under TV <= 106.7, 60 steps, 8 optimisation seeds): held-out RMSE 0.3206 -> 0.3162 m, TV 106.7 -> 107.4
# keys as in the authors' ROS dynamic_reconfigure; k_e = 0.5, k_de = 0.5.
tuned:
  k_p: 1.95515
  k_i: 0.0582454
  k_d: 0.73995
  alpha_p: 0.477839
  alpha_i: 0.229198
  alpha_d: 0.593156

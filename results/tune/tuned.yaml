# fpid tune from PS-5 (RMSE under TV <= 106.7, 60 steps, 8 optimisation seeds): held-out RMSE 0.3206 -> 0.3174 m, TV 106.7 -> 106.7
# keys as in the authors' ROS dynamic_reconfigure; k_e = 0.5, k_de = 0.5.
tuned:
  k_p: 1.95843
  k_i: 0.0710047
  k_d: 0.725954
  alpha_p: 0.48533
  alpha_i: 0.337454
  alpha_d: 0.583784

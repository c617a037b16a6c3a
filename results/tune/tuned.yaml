# fpid tune from PS-5 (RMSE under TV <= 99.1, 60 steps, 8 optimisation seeds): held-out RMSE 0.3276 -> 0.3219 m, TV 99.1 -> 98.5
# keys as in the authors' ROS dynamic_reconfigure; k_e = 0.5, k_de = 0.5.
tuned:
  k_p: 1.72958
  k_i: 0.0529214
  k_d: 0.696925
  alpha_p: 0.402654
  alpha_i: 0.0766459
  alpha_d: 0.565342

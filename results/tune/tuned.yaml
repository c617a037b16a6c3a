# fpid tune from PS-5 (RMSE under TV <= 128.2, 60 CMA-ES generations, 8 optimisation seeds): held-out RMSE 0.3301 -> 0.3189 m, TV 128.3 -> 126.9
# keys as in the authors' ROS dynamic_reconfigure; k_e = 0.5, k_de = 0.5.
tuned:
  k_p: 1.2568
  k_i: 0.0267406
  k_d: 0.888749
  alpha_p: 0.19588
  alpha_i: 0.106192
  alpha_d: 0.706047

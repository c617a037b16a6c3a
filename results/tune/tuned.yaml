# fpid tune from PS-5 (RMSE under TV <= 106.7, 60 CMA-ES generations, 8 optimisation seeds): held-out RMSE 0.3206 -> 0.3097 m, TV 106.7 -> 94.4
# keys as in the authors' ROS dynamic_reconfigure; k_e = 0.5, k_de = 0.5.
tuned:
  k_p: 0.603874
  k_i: 0.0446539
  k_d: 0.805161
  alpha_p: 0.0683687
  alpha_i: 0.281102
  alpha_d: 0.923182

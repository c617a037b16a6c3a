# fpid pareto (sms-emoa, budget 16384 flights, 4 optimisation seeds): three points of the optimisation front
# (knee, lowest RMSE, lowest TV, among those with no failed held-out flight); keys as in the
# authors' ROS dynamic_reconfigure; k_e = k_de = 0.5.
knee:
  k_p: 0.58985
  k_i: 0.0790259
  k_d: 1.09076
  alpha_p: 0.400422
  alpha_i: 0.0471206
  alpha_d: 0.99
lowest_rmse:
  k_p: 1.88419
  k_i: 0.110697
  k_d: 2.11016
  alpha_p: 0.349287
  alpha_i: 0.0259642
  alpha_d: 0.826541
lowest_tv:
  k_p: 0.362276
  k_i: 0.0796777
  k_d: 0.387472
  alpha_p: 0.973717
  alpha_i: 0.349018
  alpha_d: 0.989934

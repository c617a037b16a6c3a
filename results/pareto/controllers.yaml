# fpid pareto (sms-emoa, space paper, budget 16384 flights, 4 optimisation seeds):
# three points of the optimisation front (knee, lowest RMSE, lowest TV, among those with no failed held-out flight); keys as in the
# authors' ROS dynamic_reconfigure; k_e = k_de = 0.5.
knee:
  k_p: 0.513509
  k_i: 0.0134093
  k_d: 0.0756199
  alpha_p: 0.529375
  alpha_i: 0.0581424
  alpha_d: 0.838035
lowest_rmse:
  k_p: 5.03781
  k_i: 0.0678183
  k_d: 1.45612
  alpha_p: 0.759494
  alpha_i: 0.0799045
  alpha_d: 0.963345
lowest_tv:
  k_p: 0.0464542
  k_i: 0.0150483
  k_d: 0.0472135
  alpha_p: 0.601669
  alpha_i: 0.0714711
  alpha_d: 0.941806

# fpid pareto (sms-emoa, space paper, budget 16384 flights, 4 optimisation seeds):
# three points of the optimisation front (knee, lowest RMSE, lowest TV, among those with no failed held-out flight); keys as in the
# authors' ROS dynamic_reconfigure; k_e = k_de = 0.5.
knee:
  k_p: 0.503109
  k_i: 0.0381949
  k_d: 0.398932
  alpha_p: 0.241648
  alpha_i: 0.755127
  alpha_d: 0.939191
lowest_rmse:
  k_p: 2.20947
  k_i: 0.117119
  k_d: 1.27655
  alpha_p: 0.349185
  alpha_i: 0.987211
  alpha_d: 0.711669
lowest_tv:
  k_p: 0.0819139
  k_i: 0.0357351
  k_d: 0.0123469
  alpha_p: 0.976352
  alpha_i: 0.888045
  alpha_d: 0.99

hand: xhand_right
objective: vector
finger_scaling:
- 1.2514567367020017
- 1.1678135943430312
- 1.1095490300250426
- 1.1360426812556361
- 1.267985905161623
finger_weights:
- 1.0
- 1.0
- 1.0
- 1.0
- 1.0
operator_to_hand_rotation:
- - 1.0
  - 0.0
  - 0.0
- - 0.0
  - 1.0
  - 0.0
- - 0.0
  - 0.0
  - 1.0
max_iterations: 50
tolerance_rad: 1.0e-05
damping: 1.0e-06
regularization: 1.0e-06
filter_cutoff_hz: null
filter_rate_hz: 100.0
pinch_distance_m: 0.03
release_distance_m: 0.05
pinch_target_m: 0.0001
finger_pair_target_m: 0.03
pinch_weight: 200.0
finger_pair_weight: 400.0
wrist_weight: 10.0

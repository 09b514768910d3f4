hand: xhand_right
objective: finger
finger_scaling:
- 1.2786523291121428
- 1.198780487804879
- 1.0759010989010993
- 1.1298850574712647
- 1.4455882352941176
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
cost_tolerance: 0.01
damping: 1.0e-06
regularization: 1.0e-06
restart_error_m: 0.005
filter_cutoff_hz: 5.0
filter_rate_hz: 90.0
pinch_distance_m: 0.03
release_distance_m: 0.05
pinch_target_m: 0.0001
finger_pair_target_m: 0.03
pinch_weight: 200.0
finger_pair_weight: 400.0
wrist_weight: 10.0

# Kinematic retargeting of human hand keypoints onto the right XHand (reforce_core.retarget).
# Load with RetargetConfig.from_yaml(path); every field is validated on load. Units: m, rad, Hz.
# Per-finger lists are in finger order: thumb, index, middle, ring, pinky.
hand: xhand_right                 # HandSpec name (models/xhand_right.hand.json)
# finger: per finger, base-to-middle and base-to-tip vectors (the finger's curl, whatever the operator's palm
#   size); vector: wrist-to-fingertip vectors; dexpilot: those plus fingertip-to-fingertip pinch vectors.
# Chosen on 24 validation episodes through the synthetic operator (docs/teleoperation.md, "Choosing the
# objective and the filter"): mean joint error against the operator's own joints 0.050 rad (vector: 0.121).
objective: finger
finger_scaling: [1.0, 1.0, 1.0, 1.0, 1.0]   # robot/human length ratio per finger; calibrate_hand_scale() replaces it
finger_weights: [1.0, 1.0, 1.0, 1.0, 1.0]   # relative weight of each finger's vectors
# p_hand = R @ p_operator: maps the operator's keypoint axes onto the hand frame
# (+x radial/thumb side, +y volar/palm side, +z proximal; fingers along -z). The glove node already
# publishes in the hand frame, so identity here.
operator_to_hand_rotation:
- [1.0, 0.0, 0.0]
- [0.0, 1.0, 0.0]
- [0.0, 0.0, 1.0]
max_iterations: 50                # most Levenberg-Marquardt trial steps per frame
tolerance_rad: 1.0e-05            # stop when an accepted step moves no joint more than this
cost_tolerance: 0.01              # stop when an accepted step lowers the objective by less than this fraction
damping: 1.0e-06                  # Levenberg-Marquardt damping floor, m^2
regularization: 1.0e-06           # weight of |q - q_previous|^2, m^2/rad^2 (pull toward the last frame)
restart_error_m: 0.005            # wrist-to-tip vector error (m) above which a frame is solved again from other starts
filter_cutoff_hz: 5.0             # first-order low-pass cutoff on the output (Hz); null: off. 5 Hz: 4x less jitter
                                  # from glove noise, 32 ms time constant
filter_rate_hz: 90.0              # call rate, for the filter (Hz): once per glove frame (the Manus glove: 90 Hz)
# DexPilot only (objective: dexpilot):
pinch_distance_m: 0.03            # human thumb-finger distance that starts a pinch
release_distance_m: 0.05          # distance that ends it (hysteresis)
pinch_target_m: 0.0001            # robot thumb-finger distance asked for while pinching
finger_pair_target_m: 0.03        # distance kept between two fingers that both pinch the thumb
pinch_weight: 200.0               # weight of a pinching thumb-finger vector (others 1)
finger_pair_weight: 400.0         # weight of a finger-finger vector when both pinch the thumb
wrist_weight: 10.0                # weight of the wrist-to-fingertip vectors

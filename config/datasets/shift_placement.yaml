# Shift suite: placement error outside training: the object sits 6-12 mm off where the grasp was
# synthesised (training 0-6 mm), and further from the palm (gap 10-16 mm, training 2-10 mm).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_jitter_m: [0.006, 0.012]
palm_gap_m: [0.010, 0.016]

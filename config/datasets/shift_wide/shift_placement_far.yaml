# Wider shift suite: object placement error 10-16 mm (training 0-6 mm, shift_placement.yaml 6-12 mm).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_jitter_m: [0.010, 0.016]

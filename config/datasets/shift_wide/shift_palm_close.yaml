# Wider shift suite: the object 0-2 mm from the palm (training 2-10 mm, shift_placement.yaml 10-16 mm).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
palm_gap_m: [0.0, 0.002]

# Shift suite: slipperier objects: friction 0.55-0.7 x the training range (0.6-1.2), i.e. 0.33-0.84.
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_friction_scale: [0.55, 0.7]

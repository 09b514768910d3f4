# Shift suite: objects 1.8-2.5 x heavier than the training table's ranges.
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_mass_scale: [1.8, 2.5]

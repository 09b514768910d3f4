# Shift suite: objects 20-35 % larger than the training table's ranges (sim.objects.FAMILY_TABLE).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_size_scale: [1.2, 1.35]

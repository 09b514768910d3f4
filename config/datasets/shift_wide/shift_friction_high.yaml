# Wider shift suite: friction 1.4-1.8 x (training 1.0, shift_friction.yaml 0.55-0.7).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_friction_scale: [1.4, 1.8]

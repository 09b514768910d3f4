# Wider shift suite: objects 0.8-0.9 x their size (training 1.0, shift_object_size.yaml 1.2-1.35).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_size_scale: [0.8, 0.9]

# Wider shift suite: contact time constant 1.6-2.5 x, softer contact (training 1.0, shift_stiffness.yaml 0.4-0.6).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_timeconst_scale: [1.6, 2.5]

# Wider shift suite: objects 0.4-0.6 x their mass (training 1.0, shift_mass.yaml 1.8-2.5).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_mass_scale: [0.4, 0.6]

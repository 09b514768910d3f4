# Shift suite: stiffer contacts: the contact time constant 0.4-0.6 x the training range (a stiffer
# object answers a finger's motion with a steeper force).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
object_timeconst_scale: [0.4, 0.6]

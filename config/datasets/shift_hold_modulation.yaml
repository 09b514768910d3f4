# Shift suite: hold modulation outside training: the target force swings by 50-90 % during the hold
# (training 0-50 %).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
hold_modulation: [0.5, 0.9]

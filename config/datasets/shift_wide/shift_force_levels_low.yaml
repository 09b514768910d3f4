# Wider shift suite: force levels under training: mean levels rigid 0.5 N, cup 0.2 N (training 1.0 / 0.35 N), floor
# 0.1 N (training 0.15 N), target peaks up to 0.4 x the object's threshold (training 0.6 x) (the reflex stays at training's 0.8 x).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
force_level_mean_n: 0.5
compliant_force_level_mean_n: 0.2
force_level_range_n: [0.1, 5.0]
peak_target_fraction: 0.4

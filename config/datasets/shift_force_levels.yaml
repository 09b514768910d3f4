# Shift suite: force levels outside training: target peaks up to 0.8 x the object's threshold
# (training 0.6 x), higher mean levels (rigid 1.8 N, cup 0.6 N; training 1.0 / 0.35 N) and higher
# floors. Still force-safe demonstrations (the reflex at 0.9 x, accepted below 0.95 x).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
peak_target_fraction: 0.8
force_limit_fraction: 0.9
accept_peak_fraction: 0.95
force_level_mean_n: 1.8
compliant_force_level_mean_n: 0.6
force_level_range_n: [0.6, 5.0]
compliant_force_level_range_n: [0.25, 1.5]

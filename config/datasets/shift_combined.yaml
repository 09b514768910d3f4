# Shift suite: every axis at once, each about half as far outside training as in its own set.
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
close_s: [0.20, 0.40]
contact_stagger_s: 0.18
object_jitter_m: [0.004, 0.009]
peak_target_fraction: 0.7
force_limit_fraction: 0.85
accept_peak_fraction: 0.95
force_level_mean_n: 1.4
hold_modulation: [0.3, 0.7]
object_size_scale: [1.1, 1.2]
object_mass_scale: [1.3, 1.7]
object_friction_scale: [0.7, 0.85]
object_timeconst_scale: [0.6, 0.8]

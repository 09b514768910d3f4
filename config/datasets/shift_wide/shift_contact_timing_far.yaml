# Wider shift suite (docs/RESULTS.md, "A wider shift suite"): contact timing twice as far outside training as
# shift_contact_timing.yaml: closing in 0.10-0.20 s (training 0.30-0.70 s, the suite 0.15-0.30 s), a 0.35 s stagger
# (training 0.12 s) and a 0.05-0.10 s squeeze (training 0.15-0.40 s).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
close_s: [0.10, 0.20]
contact_stagger_s: 0.35
squeeze_s: [0.05, 0.10]

# Shift suite (issue 17 item 8): one axis outside the training ranges, every family in the test split.
# Contact timing: faster closing (training 0.30-0.70 s), twice the contact stagger (0.12 s), and a
# shorter squeeze (0.15-0.40 s). Generate and evaluate with `reforce shift-suite` (all shift_*.yaml).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
close_s: [0.15, 0.30]
contact_stagger_s: 0.25
squeeze_s: [0.08, 0.15]

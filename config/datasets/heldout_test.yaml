# Generator config of a test-only held-out set: every family goes to the test split.
# With a base seed other than the training set's (data/sim_v2 uses 0), none of its object
# instances was seen in training or validation. Used for the paper-scale evaluation
# (14,605 held-out episodes, as in the paper), see docs/RESULTS.md:
#   reforce gen-data --episodes 14605 --out data/heldout_14605 --workers 2 --seed 1 \
#       --config config/datasets/heldout_test.yaml
split_fractions: {train: 0.0, val: 0.0, test: 1.0}

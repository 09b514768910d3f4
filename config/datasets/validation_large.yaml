# Generator config of a validation-only set: every family goes to the validation split.
# The training set data/sim_v3 has only 648 validation episodes; settings whose effect is about 1 %
# of episodes (objects held, over-force during the hold) cannot be told apart on them. This set is
# drawn from the training distribution with base seed 2 (data/sim_v3 uses 0, the paper-scale
# held-out set 1), so it shares no object instance with either, and it is used to choose settings
# only, never to report:
#   reforce gen-data --episodes 3000 --out data/val_v3_3000 --workers 2 --seed 2 \
#       --config config/datasets/validation_large.yaml
split_fractions: {train: 0.0, val: 1.0, test: 0.0}

# Stage 5, the shipped model: DAgger round 2's training run, with both rounds' closed-loop samples on
# both datasets (40 % of every batch). It was trained with seeds 0 and 1 and the better on the validation split
# ships: seed 1. Its runs/dagger_round_2/tracker.pt is models/reforce_default.pt.
#   reforce train --config config/recipes/default_model/dagger_round_2.yaml
extends: behaviour_cloning.yaml
description: DAgger round 2 (the shipped model, models/reforce_default.pt)
out: runs/dagger_round_2
train:
  seed: 1
  lr_schedule: cosine
  closed_loop_samples: [data/closed_loop/dagger_round_1.npz, data/closed_loop/dagger_round_1_fast_close.npz,
                        data/closed_loop/dagger_round_2.npz, data/closed_loop/dagger_round_2_fast_close.npz]
  closed_loop_fraction: 0.4

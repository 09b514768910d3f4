# Stage 3: DAgger round 1's training run: the behaviour-cloning recipe with round 1's closed-loop
# samples (the rollouts on both datasets) in every batch (30 %) and a cosine learning-rate decay.
#   reforce train --config config/recipes/default_model/dagger_round_1.yaml
extends: behaviour_cloning.yaml
description: DAgger round 1 (behaviour cloning + round 1 closed-loop samples)
out: runs/dagger_round_1
train:
  lr_schedule: cosine
  closed_loop_samples: [data/closed_loop/dagger_round_1.npz, data/closed_loop/dagger_round_1_fast_close.npz]
  closed_loop_fraction: 0.3

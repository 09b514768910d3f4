# Stage 4: DAgger round 2's closed-loop samples: round 1's tracker rolled out as in round 1
# (same expert), on episodes and perturbations drawn with seed 2.
#   reforce closed-loop-samples --config config/recipes/default_model/dagger_round_2_rollouts.yaml --workers 2
extends: dagger_round_1_rollouts.yaml
description: DAgger round 2 rollouts of the round 1 tracker
checkpoint: runs/dagger_round_1/tracker.pt
out: data/closed_loop/dagger_round_2.npz
closed_loop:
  seed: 2

# EXPERIMENT, LOST (docs/lab_notes.md, "A ceiling that looks ahead", session 16). As
# shipped_round_envelope.yaml, with the bare policy's rollouts as well.
#   reforce train --config config/recipes/experiments/shipped_round_both.yaml
extends: shipped_round_envelope.yaml
description: sim_v3 demonstrations + the shipped tracker's rollouts with and without its envelope
out: runs/shipped_round_both
train:
  closed_loop_samples: [data/closed_loop/shipped_round_envelope.npz, data/closed_loop/shipped_round_bare.npz]

# EXPERIMENT, LOST (not shipped; docs/lab_notes.md, "A ceiling that looks ahead", session 16). One more DAgger
# round from the shipped tracker itself (models/reforce_default.pt, made on data/sim_v2), rolled out WITH its
# runtime settings (the session-15 reference envelope) on 1,500 training episodes of the force-safe data/sim_v3,
# relabelled by the chain's expert, episodes and perturbations drawn with seed 3:
#   reforce gen-data --episodes 6000 --out data/sim_v3 --workers 2 --seed 0
#   reforce closed-loop-samples --config config/recipes/experiments/shipped_round_envelope_rollouts.yaml --workers 2
extends: ../default_model/dagger_round_1_rollouts.yaml
description: a DAgger round of the shipped tracker inside its envelope, on data/sim_v3
checkpoint: models/reforce_default.pt
out: data/closed_loop/shipped_round_envelope.npz
closed_loop:
  seed: 3

# EXPERIMENT, LOST (not shipped; docs/lab_notes.md, "Hold-phase study"). DAgger round 3's training
# run, with all three rounds' closed-loop samples (40 % of every batch), the third rolled out inside
# the reference envelope.
#   reforce train --config config/recipes/experiments/dagger_round_3_envelope.yaml
# Made on the chain's data before session 25 (data/sim_v3 alone; its rounds' samples as the recipes of cc721ad
# made them, which the default recipes no longer do).
extends: ../default_model/behaviour_cloning.yaml
data: data/sim_v3
description: DAgger round 3 (closed-loop samples of rounds 1-2 and of round 3 inside the envelope)
out: runs/dagger_round_3_envelope
train:
  seed: 1
  lr_schedule: cosine
  closed_loop_samples: [data/closed_loop/dagger_round_1.npz, data/closed_loop/dagger_round_2.npz,
                        data/closed_loop/dagger_round_3_envelope.npz]
  closed_loop_fraction: 0.4

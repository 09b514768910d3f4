# Stage 1 of the shipped model (models/reforce_default.pt): behaviour cloning on the simulated
# demonstrations: data/sim_v3 and data/sim_v3_fast_close (the same generator and scene plan with the closing
# time widened to 0.10-1.0 s, config/datasets/train_fast_close.yaml), read as one source, 12,000 episodes;
# session 25 added the second (docs/lab_notes.md, "Wider timing added to the training set"). The sample
# settings here are shared by every training stage of the chain (the DAgger stages extend this file); all
# were chosen on the validation split.
#   reforce train --config config/recipes/default_model/behaviour_cloning.yaml
description: behaviour cloning on data/sim_v3 + data/sim_v3_fast_close (stage 1 of the shipped model)
data: [data/sim_v3, data/sim_v3_fast_close]
out: runs/behaviour_cloning
train:
  seed: 0
  lr_schedule: constant
  samples:
    mixture: [0.5, 0.4, 0.1]          # base, reference-stall, pose-drift
    stall_offset_max_rad: 0.2         # stalled references also shifted per finger by up to this
    force_dropout_prob: 0.0
    force_response_labels: true       # force noise moves the labels as the demonstrator would answer
    force_offset_prob: 0.2            # force-offset samples with the demonstrator's answer
    force_offset_max_n: 10.0
    held_demos_only: true             # skip demonstrations that dropped their object
    label_timing: response            # the demonstrator's answer to the state's own reading
  policy:
    input_variant: error_features

# EXPERIMENT (session 24; not shipped): the training set with wider contact timing, to see whether a tracker
# trained on faster and slower closing keeps up with fast demonstrations (docs/lab_notes.md, "Impacts, a wider
# shift suite, and fast contact timing"). Everything else is data/sim_v3's generator (same seed, so the same
# objects and splits); only these ranges widen: closing 0.10-1.0 s (sim_v3: 0.30-0.70 s), a stagger of up to
# 0.25 s (0.12 s) and a squeeze of 0.05-0.50 s (0.15-0.40 s). The shift suite's contact-timing sets are then
# inside training, so a model trained on this cannot be checked on them.
#   reforce gen-data --episodes 6000 --out data/sim_v3_wide_timing --workers 2 --seed 0 \
#       --config config/datasets/train_wide_timing.yaml
close_s: [0.10, 1.0]
contact_stagger_s: 0.25
squeeze_s: [0.05, 0.50]

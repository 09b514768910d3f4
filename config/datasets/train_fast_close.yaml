# The shipped model's second training set (session 25): data/sim_v3's generator and seed (so the same objects, scene plan and
# splits) with only the closing time widened to 0.10-1.0 s (sim_v3: 0.30-0.70 s); the contact stagger and the
# squeeze keep sim_v3's ranges (train_wide_timing.yaml widens those too). Trained on together with data/sim_v3
# (config/recipes/default_model/), so the faster and slower closing is added to the training
# distribution and the in-range demonstrations keep about three quarters of it (docs/lab_notes.md, "Wider
# timing added to the training set"). 0.10 s is about as fast as the hand can close: its flexion joints'
# velocity limit, 8.63 rad/s, is 0.086 rad per 10 ms step.
#   reforce gen-data --episodes 6000 --out data/sim_v3_fast_close --workers 2 --seed 0 \
#       --config config/datasets/train_fast_close.yaml
close_s: [0.10, 1.0]

# Runtime safety layers of the shipped tracker (models/reforce_default.pt carries them as its
# runtime_settings; tracker_node and `reforce eval` run them from the checkpoint).
# Chosen on validation only: data/sim_v3's validation split (648 episodes), then the rates (session 9)
# and the hold rules (session 11: opening-gain cap, non-flexion leak, no grip margin) on the
# validation-only data/val_v3_3000 (3,000 episodes, default suite); docs/lab_notes.md,
# "Hold-phase study" and "Chatter in the hold"; the force ceiling (session 13) on val_v3_3000 and the
# tuning shift suite data/shift_val (seed 3), "A force ceiling"; the regrip (session 14) on the same two,
# "Regrip"; the yield (session 15) on the same two, "Yield"; the ceiling's look-ahead (session 16) on the same
# two, "A ceiling that looks ahead"; the reach (session 17) on the same two, "Reaching for a missed contact"; the
# approach (session 18) on val_v3_3000 and three draws of the combined shift set (seeds 3, 6, 7), "An approach that
# stays on q*"; its wait level (session 19) on the same sets and the four ACT tuning cells (seed 100); the release
# (session 20) on val_v3_3000 and the tuning shift suite, "Pressing after the release".
# Write them into a checkpoint:  reforce runtime-settings CHECKPOINT --config config/runtime/reforce_default.yaml
force_guard: null              # reforce_core/tracker/force_guard.py (off)
reference_envelope:            # reforce_core/tracker/reference_envelope.py
  lead_rate_rad: 0.005         # rad per control step the flexion command may move ahead of q*
  lag_rate_rad: 0.005          # ... and behind it
  excess_margin_n: 0.3         # above F* + 0.3 N: may open freely (until holding), may not close
  deficit_margin_n: 0.05       # below F* - 0.05 N: may not open
  free_space_n: 0.1            # reference and measurement under 0.1 N: free space
  free_space_leak: 0.1         # a free finger's residual shrinks by 10 % per step
  grip_margin: 0.0             # F* tracked as it is (session 9-10: 5 % higher; the hold rules below hold more)
  opening_gain_rad_per_n: 0.002  # a holding finger opens at most 0.002 rad per N of excess per step
  opening_cap_after_steps: 30  # ... holding: 30 consecutive control steps (0.3 s) in contact
  opening_cap_above_n: 0.25    # ... and only where F* is above 0.25 N (a firm grip: not the ACT cup's light one)
  non_flexion_leak: 1.0        # thumb swing and index spread stay on q* (the demonstrator never moves them)
  force_ceiling_n: 2.5         # a fingertip above 2.5 N may not close (the sim's rigid objects: 3 N threshold;
  ceiling_backoff_rad: 0.01    # ... and backs off at least 0.01 rad per step; set it from your task's safe force)
  ceiling_lookahead_steps: 3   # ... also where its force, extrapolated 3 steps along its rise, is above 2.5 N:
  ceiling_lookahead_backoff_rad: 0.004  # ... then it may not close and backs off at least 0.004 rad per step
  regrip_rate_rad: 0.01        # a gripped finger that lost its contact closes back toward q* at 0.01 rad per step
  regrip_after_steps: 5        # ... gripped: 5 consecutive control steps (0.05 s) in contact
  regrip_below_fraction: 0.5   # ... lost: under 0.1 N, or under half its F*, while F* asks for more than 0.1 N
  yield_reference_below_n: 0.1 # a finger whose F* is under 0.1 N (it wants no force) ...
  yield_above_n: 2.0           # ... and that presses above 2 N (and above F* + the excess margin) ...
  yield_lead_rad: 0.0          # ... commands its flexion joints no further than their observed angles
  yield_before_grip: 1.0       # ... until it has gripped (regrip_after_steps in contact)
  reach_after_steps: 15        # a finger never gripped whose F* asked for force 15 steps (0.15 s) without a touch
                               # closes at the lead rate (rule 11; 8/10/15/20/30/60 compared on validation) ...
  reach_settled_rad: 0.004     # ... counting only steps where its q* closes by at most 0.004 rad (a reference still
                               # on its way is not a missed contact: the ACT tongs' slowed approach)
  reach_max_rad: 0.0           # ... with no limit on how far past q* it goes (docs/lab_notes.md,
                               # "Reaching for a missed contact")
  approach_max_rad: 0.01       # a finger not yet gripped closes at most 0.01 rad per flexion joint past q* (rule 12:
                               # the future-mean F* asks before the contact, and closing past q* then hits the object) ...
  approach_for_steps: 20       # ... until F* has asked 20 steps (0.2 s) without a touch (the ACT tongs' q* does not
                               # reach them; 0.005/0.01/0.02 rad and 10/20/40 steps compared on validation;
                               # docs/lab_notes.md, "An approach that stays on q*") ...
  approach_wait_above_n: 0.02  # ... counting the steps where F* is above 0.02 N (session 19; 0.1 N in session 18: the
                               # ACT cup's light F* then never started the wait; chosen on validation and the four ACT
                               # tuning cells, lab notes, same section)
  release_after_steps: 10      # a finger whose F* asked for force once, then stayed under 0.1 N for 10 steps (0.1 s),
                               # and that still touches ... (rule 13, session 20; docs/lab_notes.md, "Pressing after
                               # the release")
  release_lead_rad: 0.0        # ... commands its flexion joints no further than their observed angles

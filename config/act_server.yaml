# Parameters of act_node (node name: act_server), the ACT reference server. Load with
#   act_node --ros-args --params-file config/act_server.yaml
act_server:
  ros__parameters:
    hand: xhand_right
    task: paper_cup                   # paper_cup or tongs: the checkpoint must be for it
    checkpoint: ""                    # ACT checkpoint (.pt); "" = models/act_<task>.pt
    rate_hz: 100.0                    # Hz: q* and F* published once per period (the control rate)
    query_rate_hz: 10.0               # Hz: policy queries (chunks of 32 control steps)
    background_query: true            # each query on a worker thread: the 100 Hz publish never waits for the network
    history_source: commanded         # commanded (/xhand/joint_command) or observed (/xhand/joint_states)
    recency: 0.1                      # temporal ensembling: weight exp(-recency * queries since); < 0 = oldest first
    nominal_duration_s: 0.0           # s over which the phase goes 0 -> 1; 0 = the checkpoint's mean demo length
    approach_rate_rad: 0.0            # rad per control step: slow approach where the F* forecast expects contact (0 = off;
                                      # tongs: 0.01, in config/force_cap/tongs.yaml; docs/act.md "Slow approach")
    approach_force_n: 0.05            # N: the F* forecast at which a finger expects contact
    approach_preview_steps: 20        # control steps the F* forecast looks ahead
    approach_contact_closure_rad: [0.0, 0.0, 0.0, 0.0, 0.0]   # rad per finger (thumb, index, middle, ring, pinky):
                                      # closure (flexion sum) of the latest history joints at which a finger expects
                                      # contact whatever its forecast; 0 = the forecast alone

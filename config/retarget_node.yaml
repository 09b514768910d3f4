# Parameters of retarget_node (node name: retarget). Load with
#   retarget_node --ros-args --params-file config/retarget_node.yaml
retarget:
  ros__parameters:
    hand: xhand_right
    retarget_config: ""               # retargeting YAML; "" = config/retarget/xhand_right.yaml (a human bag ships its operator's retarget.yaml)
    rate_hz: 100.0                    # Hz: one q*, F* pair per period
    staleness_timeout_s: 0.25         # s: hold the last reference when keypoints or forces are older
    force_gain: [1.0]                 # robot N per operator N: one value, or [thumb, index, middle, ring, pinky]
    max_force_n: 10.0                 # N: cap of F*
    resample: latest                  # latest (zero-order hold, least latency) | interpolate (one glove period behind)
    publish_on_keypoints: true        # publish each glove frame as it is retargeted; the timer fills periods without one

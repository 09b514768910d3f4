# Parameters of reference_player_node (node name: reference_player). Load with
#   reference_player_node --ros-args --params-file config/reference_player.yaml
# Services: ~/start and ~/stop (std_srvs/Trigger).
reference_player:
  ros__parameters:
    hand: xhand_right
    bag: ""                           # rosbag2 directory (mcap or sqlite3); "" = the shipped default bag
    start_delay_s: 1.0                # s before an autostarted playback begins
    loop: false
    autostart: true
    min_subscribers: 0                # a playback waits until each reference topic has this many matched subscriptions

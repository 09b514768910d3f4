# Parameters of human_bag_player_node (node name: human_bag_player). Load with
#   human_bag_player_node --ros-args --params-file config/human_bag_player.yaml
# Services: ~/start and ~/stop (std_srvs/Trigger).
human_bag_player:
  ros__parameters:
    hand: xhand_right
    bag: ""                           # human bag (make-human-bag); "" = bags/cylinder_human
    start_delay_s: 1.0                # s before an autostarted playback begins
    loop: false
    autostart: true
    min_subscribers: 0                # autostart waits until /manus/skeleton has this many subscribers
    fsr_device_link: ""               # symlink to create to the FSR pty (e.g. /tmp/reforce_fsr); fsr_node opens it

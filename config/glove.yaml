# Parameters of glove_node (node name: glove_node). Load with
#   glove_node --ros-args --params-file config/glove.yaml
# In: /manus/skeleton (geometry_msgs/PoseArray, the Manus publisher's 25 nodes, m).
# Out: /human/hand_keypoints (PoseArray, 21 keypoints, m, hand frame "human_hand", the glove's stamp),
#      /human/wrist_pose (PoseStamped, the wrist node's pose after the frame change).
glove_node:
  ros__parameters:
    hand: xhand_right
    expected_hand: right              # right | left: a skeleton of the other hand is dropped (wrong_hand)
    # For each of the 21 keypoints (MediaPipe order) the Manus node it is read from; the metacarpal
    # nodes 5, 10, 15, 20 of index..pinky are left out.
    manus_to_keypoints: [0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24]
    # Glove frame -> right-handed frame, 3x3 row-major. Default: Unity-style left-handed
    # (x right, y up, z forward) -> ROS (x forward, y left, z up). Identity if already right-handed.
    frame_change: [0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    # Right-handed glove wrist frame -> hand frame (+x radial, +y volar, +z proximal), 3x3 row-major
    # rotation. Default: glove x along the fingers, y to the thumb side, z out of the back of the hand.
    operator_to_hand_rotation: [0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0]
    skeleton_in_wrist_frame: true     # false: positions are world-frame; expressed in the wrist node's frame first
    wrist_frame_id: ""                # frame_id of /human/wrist_pose; "" = the skeleton's frame_id

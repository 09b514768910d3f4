"""Kinematic retargeting: human hand keypoints -> XHand joint reference q*.

    from reforce_core.retarget.config import RetargetConfig
    from reforce_core.retarget.robot_keypoints import robot_keypoints
    retargeter = RetargetConfig.from_yaml("config/retarget/xhand_right.yaml").build(spec)
    q = retargeter.retarget(keypoints)          # [21, 3] m, hand frame -> [n_joints] rad, in limits

Modules: keypoints (the 21-point layout), robot_keypoints (the robot's own keypoints),
objectives (vector, DexPilot), solver (box-constrained Levenberg-Marquardt), filter (low-pass),
retargeter (the stateful call), config (RetargetConfig + build). This package file imports
nothing, so the light keypoints layout can be used without Pinocchio.
"""

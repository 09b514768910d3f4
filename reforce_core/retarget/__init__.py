"""Kinematic retargeting: human hand keypoints -> XHand joint reference q*."""

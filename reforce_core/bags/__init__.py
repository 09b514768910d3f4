"""Bags as the data plane, ROS-free: as-of alignment onto the control clock, bag episodes as dataset
records, offline translation and the LeRobot export. Bag I/O (rosbags, message layouts) is the wire
contract's (``reforce_msgs_py.bags``); this package works on the arrays it reads."""

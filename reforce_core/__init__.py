"""ReForce core: every algorithm, with no ROS import.

Layers above (reforce_msgs_py, reforce_ros) import this package; it imports
neither of them.
"""
__version__ = "0.1.0"

"""Launch the ReForce graph on a full ROS 2 Jazzy install (after ``colcon build``; ``source install/setup.bash``).

    ros2 launch reforce_ros reforce_graph.launch.py bag:=/path/to/bag controller:=tracker_node

Starts sim_driver_node (the scene from the bag's scene.json), reference_player_node (the bag)
and the controller node (tracker_node or admittance_node), each with its YAML from
share/reforce_ros/config. Arguments: bag, scene_file (default: <bag>/scene.json), controller,
checkpoint, use_sim_time (true also makes the driver publish /clock).
The human side is optional: glove:=true adds glove_node (/manus/skeleton -> /human/hand_keypoints,
/human/wrist_pose); fsr:=true adds fsr_node on fsr_port with fsr_calibration (-> /human/fingertip_force).

This file needs the ``launch`` / ``launch_ros`` packages, which are not on machines that have
rclpy from the Python index only; there, use ``graph_runner`` (same graph, one process).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node

PACKAGE = "reforce_ros"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, "config")
    default_bag = os.path.join(share, "bags", "cylinder_offset")
    bag = LaunchConfiguration("bag")
    scene = LaunchConfiguration("scene_file")
    controller = LaunchConfiguration("controller")
    use_sim_time = LaunchConfiguration("use_sim_time")
    is_tracker = PythonExpression(["'", controller, "' == 'tracker_node'"])
    fsr_port = LaunchConfiguration("fsr_port")
    fsr_calibration = LaunchConfiguration("fsr_calibration")
    return LaunchDescription([
        DeclareLaunchArgument("bag", default_value=default_bag, description="reference bag directory"),
        DeclareLaunchArgument("scene_file", default_value=PathJoinSubstitution([bag, "scene.json"]),
                              description="scene for the simulation driver"),
        DeclareLaunchArgument("controller", default_value="tracker_node",
                              description="tracker_node (ReForce) or admittance_node"),
        DeclareLaunchArgument("checkpoint", default_value="", description="ReForce checkpoint; empty: shipped"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="run on the driver's /clock (the driver then publishes it)"),
        DeclareLaunchArgument("glove", default_value="false", description="start glove_node (Manus skeleton in)"),
        DeclareLaunchArgument("fsr", default_value="false", description="start fsr_node (fingertip FSRs, serial)"),
        DeclareLaunchArgument("fsr_port", default_value="/dev/ttyACM0", description="fsr_node's serial device"),
        DeclareLaunchArgument("fsr_calibration", default_value="",
                              description="fsr_node's calibration YAML (reforce calibrate-fsr); empty: raw counts"),
        Node(package=PACKAGE, executable="sim_driver_node", name="sim_driver", output="screen",
             parameters=[os.path.join(config, "sim_driver.yaml"),
                         {"scene_file": scene, "publish_clock": use_sim_time}]),
        Node(package=PACKAGE, executable="reference_player_node", name="reference_player", output="screen",
             parameters=[os.path.join(config, "reference_player.yaml"),
                         {"bag": bag, "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="tracker_node", name="tracker", output="screen",
             condition=IfCondition(is_tracker),
             parameters=[os.path.join(config, "tracker.yaml"),
                         {"checkpoint": LaunchConfiguration("checkpoint"), "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="admittance_node", name="admittance", output="screen",
             condition=UnlessCondition(is_tracker),
             parameters=[os.path.join(config, "admittance.yaml"), {"use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="glove_node", name="glove_node", output="screen",
             condition=IfCondition(LaunchConfiguration("glove")),
             parameters=[os.path.join(config, "glove.yaml"), {"use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="fsr_node", name="fsr_node", output="screen",
             condition=IfCondition(LaunchConfiguration("fsr")),
             parameters=[os.path.join(config, "fsr.yaml"),
                         {"port": fsr_port, "calibration_file": fsr_calibration, "use_sim_time": use_sim_time}]),
    ])

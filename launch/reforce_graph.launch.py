"""Launch the ReForce graph on a full ROS 2 Jazzy install (after ``colcon build``; ``source install/setup.bash``).

    ros2 launch reforce_ros reforce_graph.launch.py bag:=/path/to/bag controller:=tracker_node

Starts sim_driver_node (the scene from the bag's scene.json), reference_player_node (the bag)
and the controller node (tracker_node or admittance_node), each with its YAML from
share/reforce_ros/config. Arguments: bag, scene_file (default: <bag>/scene.json), controller,
checkpoint, use_sim_time (true also makes the driver publish /clock).
The human side is optional: glove:=true adds glove_node (/manus/skeleton -> /human/hand_keypoints,
/human/wrist_pose); fsr:=true adds fsr_node on fsr_port with fsr_calibration (-> /human/fingertip_force).

Teleoperation: ``teleop:=true`` replaces reference_player_node with the human side:
human_bag_player_node (``human_bag``, default the shipped bags/cylinder_human: the glove skeleton
on /manus/skeleton and the FSR lines on a pseudo-terminal linked at /tmp/reforce_fsr), glove_node,
fsr_node (reading that pty, with the bag's fsr_calibration.yaml) and retarget_node (the bag's
retarget.yaml); the driver then simulates the human bag's scene. With a real glove and FSR board,
leave the player out (``human_bag:=none``): fsr_node then reads ``fsr_port`` with
``fsr_calibration``::

    ros2 launch reforce_ros reforce_graph.launch.py teleop:=true
    ros2 launch reforce_ros reforce_graph.launch.py teleop:=true human_bag:=none fsr_port:=/dev/ttyACM0 \
        fsr_calibration:=/path/to/fsr_calibration.yaml

This file needs the ``launch`` / ``launch_ros`` packages, which are not on machines that have
rclpy from the Python index only; there, use ``graph_runner`` (same graph, one process).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "reforce_ros"
PTY_LINK = "/tmp/reforce_fsr"   # where human_bag_player_node links its FSR pseudo-terminal in teleop mode


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, "config")
    default_bag = os.path.join(share, "bags", "cylinder_offset")
    bag = LaunchConfiguration("bag")
    scene = LaunchConfiguration("scene_file")
    controller = LaunchConfiguration("controller")
    use_sim_time = LaunchConfiguration("use_sim_time")
    teleop = LaunchConfiguration("teleop")
    human_bag = LaunchConfiguration("human_bag")
    default_human_bag = os.path.join(share, "bags", "cylinder_human")
    def beside_human_bag(name):   # a file the human bag carries; '' (the node's default) without a bag
        return PythonExpression(["'' if '", human_bag, "' == 'none' else '",
                                 PathJoinSubstitution([human_bag, name]), "'"])

    plays_human_bag = PythonExpression(["'", teleop, "' == 'true' and '", human_bag, "' != 'none'"])
    is_tracker = PythonExpression(["'", controller, "' == 'tracker_node'"])
    fsr_port = LaunchConfiguration("fsr_port")
    fsr_calibration = LaunchConfiguration("fsr_calibration")
    return LaunchDescription([
        DeclareLaunchArgument("bag", default_value=default_bag, description="reference bag directory"),
        DeclareLaunchArgument("teleop", default_value="false",
                              description="true: the human side (glove_node, fsr_node, retarget_node) makes the reference"),
        DeclareLaunchArgument("human_bag", default_value=default_human_bag,
                              description="human bag the player replays in teleop mode; 'none': a live glove and FSR board"),
        DeclareLaunchArgument("scene_file", default_value=PythonExpression([
            "'", PathJoinSubstitution([human_bag, "scene.json"]), "' if '", teleop, "' == 'true' and '", human_bag,
            "' != 'none' else '", PathJoinSubstitution([bag, "scene.json"]), "'"]),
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
             condition=UnlessCondition(teleop),
             parameters=[os.path.join(config, "reference_player.yaml"),
                         {"bag": bag, "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="human_bag_player_node", name="human_bag_player", output="screen",
             condition=IfCondition(plays_human_bag),
             parameters=[os.path.join(config, "human_bag_player.yaml"),
                         {"bag": human_bag, "fsr_device_link": PTY_LINK, "min_subscribers": 1,
                          "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="retarget_node", name="retarget", output="screen",
             condition=IfCondition(teleop),
             parameters=[os.path.join(config, "retarget_node.yaml"),
                         {"retarget_config": beside_human_bag("retarget.yaml"),
                          "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="tracker_node", name="tracker", output="screen",
             condition=IfCondition(is_tracker),
             parameters=[os.path.join(config, "tracker.yaml"),
                         {"checkpoint": LaunchConfiguration("checkpoint"), "use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="admittance_node", name="admittance", output="screen",
             condition=UnlessCondition(is_tracker),
             parameters=[os.path.join(config, "admittance.yaml"), {"use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="glove_node", name="glove_node", output="screen",
             condition=IfCondition(PythonExpression(["'", LaunchConfiguration("glove"), "' == 'true' or '",
                                                     teleop, "' == 'true'"])),
             parameters=[os.path.join(config, "glove.yaml"), {"use_sim_time": use_sim_time}]),
        Node(package=PACKAGE, executable="fsr_node", name="fsr_node", output="screen",
             condition=IfCondition(PythonExpression(["'", LaunchConfiguration("fsr"), "' == 'true' or '",
                                                     teleop, "' == 'true'"])),
             parameters=[os.path.join(config, "fsr.yaml"),
                         {"port": PythonExpression(["'", PTY_LINK, "' if ", plays_human_bag, " else '", fsr_port, "'"]),
                          "calibration_file": PythonExpression(["'", beside_human_bag("fsr_calibration.yaml"),
                                                                "' if ", plays_human_bag, " else '",
                                                                fsr_calibration, "'"]),
                          "use_sim_time": use_sim_time}]),
    ])

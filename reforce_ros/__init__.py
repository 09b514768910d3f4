"""reforce_ros: the ReForce ROS 2 node graph, thin adapters over reforce_core.

One module per node, each with ``main()`` (a console script of the same name):

- ``sim_driver_node``        MuJoCo hand + object scene; publishes q and F, takes q_cmd and a wrist target
- ``tracker_node``           ReForce closed-loop force tracker (``controller_node.ControllerNode``)
- ``admittance_node``        the admittance baseline, same node class
- ``reference_player_node``  plays (q*, F*) from a rosbag2 bag
- ``graph_runner``           several of these nodes in one process with one executor

``common`` holds the shared plumbing: parameters with descriptions, the input
drop bookkeeping, and the clean-shutdown ``run_nodes``.
"""

"""The ROS 2 layer: the only part of the package that imports rclpy or message types.

Each module converts, declares or spins; the planning, the world model and the checks live in
the ROS-free core one package up.

* :mod:`.planner`, :mod:`.simulator`: the two nodes, each a sub-package of its parts;
* :mod:`.conversions`: messages <-> core types (pure functions);
* :mod:`.params`: ROS parameter descriptors and validation from the parameter table;
* :mod:`.qos`: the QoS profiles and the latched-and-live subscription;
* :mod:`.diagnostics`: ``/diagnostics`` statuses of both nodes;
* :mod:`.main`: a node process's life (init, spin, signals, shutdown) and the entry points.
"""

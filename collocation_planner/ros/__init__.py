"""The ROS 2 layer: the only part of the package that imports rclpy or message types.

Each module converts, declares or spins; the planning, the world model and the checks live in
the ROS-free core one package up.

* :mod:`.conversions`: messages <-> core types (pure functions);
* :mod:`.answers`: the error vocabulary and the plan answers (Trigger JSON, action result);
* :mod:`.params`: ROS parameter descriptors and validation from the parameter table;
* :mod:`.qos`: the QoS profiles and the latched-and-live subscription;
* :mod:`.main`: a node process's life (init, spin, signals, shutdown) and the entry points;
* :mod:`.planner_node`, :mod:`.simulator_node`: the two nodes.
"""

"""The simulator node (``simulator_node``, node name ``vehicle_simulator``) and its parts.

* :mod:`.node`: the node, glue around :class:`~collocation_planner.runtime.simulator.Simulator`;
* :mod:`.outputs`: what it publishes (poses, obstacles, simulated paths, the replay report);
* :mod:`.report_messages`: the replay report as a ``SimulatorReport`` message.
"""

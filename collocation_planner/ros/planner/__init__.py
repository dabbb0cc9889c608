"""The planner node (``planner_node``, node name ``collocation_planner``) and its parts.

* :mod:`.node`: the lifecycle node itself, glue between its parts;
* :mod:`.interfaces`: what a configured node subscribes to and publishes;
* :mod:`.inputs`: the subscriptions that feed the ROS-free planner inputs;
* :mod:`.action`, :mod:`.service`: the ``~/plan_paths`` action and the Trigger services;
* :mod:`.answers`: the error vocabulary and the plan answers (Trigger JSON, action result);
* :mod:`.replanner`: receding-horizon replanning on a timer;
* :mod:`.health`: ``/diagnostics`` and the logged lifecycle transitions.
"""

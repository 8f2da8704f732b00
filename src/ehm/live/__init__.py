"""Live view of a running graph in Foxglove (issue 19): the graph's topics, the plots a user watches and a
3D scene of the arm over the Foxglove WebSocket protocol.

- :mod:`~ehm.live.model` — the tracking values derived from the topics (no ROS);
- :mod:`~ehm.live.scene` — the arm's 3D scene and transforms as Foxglove messages (no ROS);
- :mod:`~ehm.live.layout` — the Foxglove layout shipped in ``config/foxglove/`` (no ROS);
- :mod:`~ehm.live.bridge` — the rclpy node with the foxglove-sdk WebSocket server.

Run it with ``scripts/run.py SCENARIO --live PORT`` or, for a graph already running, ``scripts/live.py``.
"""

"""Live view: a Foxglove WebSocket server (``foxglove-sdk``) that forwards ROS topics as they arrive.

:class:`~tugwar_ros.live.server.LiveServer` is the ROS-free part (one Foxglove channel per topic,
with the ``ros2msg`` schema the recorder writes, fed the serialized CDR bytes unchanged);
``tugwar_ros.nodes.live_view`` is the node that subscribes raw to every topic and feeds it, as the
``live_view`` executable and as ``tugwar lab --live [PORT]``.
"""

from tugwar_ros.live.server import DEFAULT_HOST, DEFAULT_PORT, MAX_TOPICS, LiveServer, check_port

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "MAX_TOPICS", "LiveServer", "check_port"]

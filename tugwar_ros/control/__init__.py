"""The fleet's control policy, ROS-free (numpy/scipy): tables, planner, learning, dwell-time LP.

The selector node (:mod:`tugwar_ros.nodes.selector`) is a thin adapter around :class:`Planner`.
"""

from tugwar_ros.control.planner import Planner
from tugwar_ros.control.records import FleetModel, Mode, Step
from tugwar_ros.control.settings import DEFAULT_STRATEGY, STRATEGIES, Settings, Strategy

__all__ = ["DEFAULT_STRATEGY", "STRATEGIES", "FleetModel", "Mode", "Planner", "Settings", "Step", "Strategy"]

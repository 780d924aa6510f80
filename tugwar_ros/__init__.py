"""tugwar_ros: a ROS 2 lab for selective control of multi-helical magnetic micro-swimmers.

The physics lives in :mod:`tugwar_ros.model` (numpy/scipy only, no rclpy); file formats in
:mod:`tugwar_ros.io`; the ``tugwar`` command in :mod:`tugwar_ros.cli`.  The model follows
"Micro-Tug-of-War: A Selective Control Mechanism for Magnetic Swimmers"; equation numbers in
comments are the paper's.
"""

__version__ = "0.1.0"

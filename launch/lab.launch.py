"""The tugwar lab as separate processes: field generator, swimmer simulator (the clock, in sim
time), selector, and optionally the recorder, each with its shipped params file.

    ros2 launch tugwar_ros lab.launch.py
    ros2 launch tugwar_ros lab.launch.py time_scale:=5.0 clock_rate:=250.0 model:=coupled record:=true

lab.launch.xml is the same launch in XML (test/test_launch.py checks that they agree).  The field
generator takes rotation_axis and amplitude from its params file: for a lab file with another axis
or reference field, give it a params file of your own.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "tugwar_ros"


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    arguments = [
        DeclareLaunchArgument("lab_file", default_value=os.path.join(config, "lab.yaml"),
                              description="lab YAML: fleet, goals, scales (default: the shipped one)"),
        DeclareLaunchArgument("use_sim_time", default_value="true",
                              description="sim time: the swimmer simulator publishes /clock"),
        DeclareLaunchArgument("time_scale", default_value="10.0",
                              description="sim seconds per wall second (with use_sim_time)"),
        DeclareLaunchArgument("clock_rate", default_value="500.0",
                              description="/clock ticks per wall second: 50 per sim second (50 x time_scale, "
                                          "at most 1000)"),
        DeclareLaunchArgument("record", default_value="false",
                              description="also record every topic (runs/DATE-TIME.mcap)"),
        DeclareLaunchArgument("model", default_value="decoupled",
                              description="the selector's velocity model: decoupled, coupled or mean-field"),
        DeclareLaunchArgument("strategy", default_value="simultaneous",
                              description="the selector's strategy: sequential or simultaneous"),
        DeclareLaunchArgument("calibration_file", default_value="",
                              description="the selector starts from this calibration JSON (empty: none)"),
        DeclareLaunchArgument("save_calibration", default_value="",
                              description="the selector writes what it measured here at done / failed (empty: not)"),
    ]
    sim_time = {"use_sim_time": LaunchConfiguration("use_sim_time")}
    lab_file = {"lab_file": LaunchConfiguration("lab_file")}

    def lab_node(executable, overrides, params_file=True, condition=None):
        parameters = [os.path.join(config, f"{executable}_params.yaml")] if params_file else []
        return Node(package=PACKAGE, executable=executable, name=executable, output="screen",
                    parameters=parameters + [{**sim_time, **overrides}], condition=condition)

    return LaunchDescription(arguments + [
        lab_node("swimmer_simulator", {"time_scale": LaunchConfiguration("time_scale"),
                                       "clock_rate": LaunchConfiguration("clock_rate"), **lab_file}),
        lab_node("field_generator", {}),
        lab_node("selector", {**lab_file, "model": LaunchConfiguration("model"),
                              "strategy": LaunchConfiguration("strategy"),
                              "calibration_file": LaunchConfiguration("calibration_file"),
                              "save_calibration": LaunchConfiguration("save_calibration")}),
        lab_node("recorder", lab_file, params_file=False, condition=IfCondition(LaunchConfiguration("record"))),
    ])

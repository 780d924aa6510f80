<?xml version="1.0"?>
<!--
  The tugwar lab as separate processes: field generator, swimmer simulator (the clock, in sim time),
  selector, and optionally the recorder, each with its shipped params file.
    ros2 launch tugwar_ros lab.launch.xml
    ros2 launch tugwar_ros lab.launch.xml time_scale:=5.0 clock_rate:=250.0 model:=coupled record:=true
    ros2 launch tugwar_ros lab.launch.xml calibration_file:=/abs/fleet.json save_calibration:=/abs/fleet.json
  lab.launch.py is the same launch in Python (test/test_launch.py checks that they agree).
  The field generator takes rotation_axis and amplitude from its params file: for a lab file with
  another axis or reference field, give it a params file of your own.
-->
<launch>
  <arg name="lab_file" default="$(find-pkg-share tugwar_ros)/config/lab.yaml"
       description="lab YAML: fleet, goals, scales (default: the shipped one)"/>
  <arg name="use_sim_time" default="true" description="sim time: the swimmer simulator publishes /clock"/>
  <arg name="time_scale" default="10.0" description="sim seconds per wall second (with use_sim_time)"/>
  <arg name="clock_rate" default="500.0"
       description="/clock ticks per wall second: 50 per sim second (50 x time_scale, at most 1000)"/>
  <arg name="record" default="false" description="also record every topic (runs/DATE-TIME.mcap)"/>
  <arg name="model" default="decoupled" description="the selector's velocity model: decoupled, coupled or mean-field"/>
  <arg name="strategy" default="simultaneous"
       description="the selector's strategy: sequential or simultaneous"/>
  <arg name="calibration_file" default=""
       description="the selector starts from this calibration JSON (empty: none)"/>
  <arg name="save_calibration" default=""
       description="the selector writes what it measured here at done / failed (empty: not)"/>

  <node pkg="tugwar_ros" exec="swimmer_simulator" name="swimmer_simulator" output="screen">
    <param from="$(find-pkg-share tugwar_ros)/config/swimmer_simulator_params.yaml"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="time_scale" value="$(var time_scale)"/>
    <param name="clock_rate" value="$(var clock_rate)"/>
    <param name="lab_file" value="$(var lab_file)"/>
  </node>
  <node pkg="tugwar_ros" exec="field_generator" name="field_generator" output="screen">
    <param from="$(find-pkg-share tugwar_ros)/config/field_generator_params.yaml"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
  <node pkg="tugwar_ros" exec="selector" name="selector" output="screen">
    <param from="$(find-pkg-share tugwar_ros)/config/selector_params.yaml"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="lab_file" value="$(var lab_file)"/>
    <param name="model" value="$(var model)"/>
    <param name="strategy" value="$(var strategy)"/>
    <param name="calibration_file" value="$(var calibration_file)"/>
    <param name="save_calibration" value="$(var save_calibration)"/>
  </node>
  <node pkg="tugwar_ros" exec="recorder" name="recorder" output="screen" if="$(var record)">
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="lab_file" value="$(var lab_file)"/>
  </node>
</launch>

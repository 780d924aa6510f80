# swimmer_simulator parameters (ros2 run tugwar_ros swimmer_simulator --ros-args --params-file this)
/**/swimmer_simulator:
  ros__parameters:
    lab_file: ""               # empty: the shipped config/lab.yaml
    publish_rate: 50.0         # Hz (ROS time)
    max_step: 0.004            # s, fixed RK4 step
    time_scale: 1.0            # sim s per wall s, with use_sim_time:=true
    clock_rate: 100.0          # Hz wall: integration loop and /clock
    field_timeout: 1.0         # s: older field/state = no field
    frame_id: lab
    per_motor_topics: true
    per_motor_limit: 16        # motors: a larger fleet has no per-motor topics
    publish_markers: true
    marker_rate: 10.0          # Hz

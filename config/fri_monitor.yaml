# fri_monitor parameters (ros__parameters format).
#   ros2 run pegimp_ros fri_monitor --ros-args --params-file config/fri_monitor.yaml
# On the cell PC, host is the PC's address on the robot's KONI network (the robot
# application's FRI client IP); the controller sends to host:port.
/**:
  ros__parameters:
    host: "127.0.0.1"
    port: 30200
    publish_decimation: 1       # 1 = every monitoring message (e.g. 200 Hz at 5 ms)
    link_timeout_s: 0.5
    diagnostics_period_s: 1.0
    robot_model: "iiwa14"       # or iiwa7: kinematics of the estimated wrench
    wrench_damping: 0.02
    estimated_wrench_frame_id: "lbr_link_0"
    measured_wrench_frame_id: "lbr_link_ee"

# robot_bridge parameters (ros__parameters format).
#   ros2 run pegimp_ros robot_bridge --ros-args --params-file config/robot_bridge.yaml
#   pegimp run robot_bridge --ros-args --params-file config/robot_bridge.yaml
# For several cells start one bridge per namespace: --ros-args -r __ns:=/cell1 ...
# (the "/**" key applies these values in any namespace).
/**:
  ros__parameters:
    backend: sim            # sim | sunrise | replay | physics
    # sunrise: the Sunrise application's command channel (docs/sunrise_protocol.md)
    host: 127.0.0.1
    port: 30001
    connect_timeout_s: 5.0
    read_timeout_s: 2.0
    # shared secret of the Sunrise channel: a file whose first line is the secret; empty reads
    # $PEGIMP_SUNRISE_SECRET_FILE, else $PEGIMP_SUNRISE_SECRET (never put the secret itself here)
    secret_file: ""
    # replay: recorded data to answer from (docs/adaptive.md)
    replay_data: ""
    # sim, replay, physics: the simulated stand-ins (docs/sim.md, docs/physics.md)
    seed: 0
    time_scale: 1.0         # 1 = real time (~22 s per trial), 0 = as fast as possible
    wrench_rate_hz: 100.0
    force_limit_n: 55.0
    # both
    frame_id: lbr_tcp
    default_trial_timeout_s: 60.0
    diagnostics_period_s: 1.0
    result_history: 0       # >0: keep the last N results for subscribers that come back (a cell PC: 10)

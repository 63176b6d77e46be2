# robot_bridge parameters (ros__parameters format).
#   ros2 run pegimp_ros robot_bridge --ros-args --params-file config/robot_bridge.yaml
#   pegimp run robot_bridge --ros-args --params-file $(pegimp config-path robot_bridge)
# For several cells start one bridge per namespace: --ros-args -r __ns:=/cell1 ...
# (the "/**" key applies these values in any namespace).
# The parameters are the registry's (pegimp_ros/robot/registry.py): `backend`, then the options
# each backend class declares (its `options`), then the bridge's own. `pegimp run robot_bridge
# --help` lists them all with the backends that take each; the bridge ignores the options of
# the backends not chosen, and refuses a name it does not declare.
/**:
  ros__parameters:
    backend: sim            # a name in robot/registry.py BACKENDS: sim | sunrise | replay | physics
    # sunrise options: the Sunrise application's command channel (docs/sunrise_protocol.md)
    host: 127.0.0.1
    port: 30001
    connect_timeout_s: 5.0
    read_timeout_s: 2.0
    # shared secret of the Sunrise channel: a file whose first line is the secret; empty reads
    # $PEGIMP_SUNRISE_SECRET_FILE, else $PEGIMP_SUNRISE_SECRET (never put the secret itself here)
    secret_file: ""
    # replay option: recorded data to answer from (docs/adaptive.md)
    replay_data: ""
    # sim, replay, physics options: the simulated stand-ins (docs/sim.md, docs/physics.md)
    seed: 0
    time_scale: 1.0         # 1 = real time (~22 s per trial), 0 = as fast as possible
    wrench_rate_hz: 100.0
    force_limit_n: 55.0
    # the bridge itself, whatever the backend
    frame_id: lbr_tcp
    default_trial_timeout_s: 60.0
    diagnostics_period_s: 1.0
    result_history: 0       # >0: keep the last N results for subscribers that come back (a cell PC: 10)

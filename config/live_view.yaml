# live_view parameters (ros__parameters format): the Foxglove live view (docs/live.md).
#   ros2 run pegimp_ros live_view --ros-args --params-file config/live_view.yaml
# host 127.0.0.1 serves this PC only; 0.0.0.0 lets anyone who reaches the port watch.
/**:
  ros__parameters:
    host: "127.0.0.1"
    port: 8765
    backlog: 1024               # messages buffered per viewer; a slower one loses its oldest
    queue_size: 10000           # messages waiting for the server thread (oldest dropped, counted)
    cells: [""]                 # cell namespaces, e.g. ["/cell1", "/cell2"]; others are found
    topics: ["**/pegimp/**", "/diagnostics"]
    campaign_dir: ""            # an adaptive campaign's directory: its proposals in the summary
    summary_period_s: 1.0
    discovery_period_s: 0.5

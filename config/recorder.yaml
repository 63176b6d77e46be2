# Parameters of the pegimp recorder node (ros2 run pegimp_ros recorder --ros-args
# --params-file config/recorder.yaml, or pegimp run recorder --ros-args --params-file ...).
recorder:
  ros__parameters:
    # Bag directory to create; it must not exist. Empty: pegimp_<date>-<time> in the
    # working directory. Usually given on the command line: -p output_dir:=/data/bags/run_01
    output_dir: ""
    # Topic patterns: ** any characters, * one name segment. The default records every topic
    # with a pegimp segment in any namespace (/pegimp/..., /cell1/pegimp/...) and /diagnostics.
    topics: ["**/pegimp/**", "/diagnostics"]
    # MCAP chunk compression: zstd | lz4 | none (rosbag2's default is none).
    compression: zstd
    # Start a new file at this size (MiB) or after this duration (s); 0 = never.
    split_size_mb: 0.0
    split_duration_s: 0.0
    # Write buffered messages to disk this often, s: a killed recorder loses at most this.
    flush_period_s: 1.0
    # Look for new matching topics this often, s.
    discovery_period_s: 0.5
    # Log per-topic counts this often, s.
    status_period_s: 10.0
    # A JSON object of strings for metadata.yaml's custom_data (rosbag2): what ran.
    # `pegimp campaign` sets it; empty: none.
    custom_data: ""

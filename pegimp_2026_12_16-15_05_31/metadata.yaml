rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 10000132573
  starting_time:
    nanoseconds_since_epoch: 1797433532774941057
  message_count: 11
  topics_with_message_count:
    - topic_metadata:
        name: /diagnostics
        type: diagnostic_msgs/msg/DiagnosticArray
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
      message_count: 11
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - pegimp_2026_12_16-15_05_31_0.mcap
  files:
    - path: pegimp_2026_12_16-15_05_31_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1797433532774941057
      duration:
        nanoseconds: 10000132573
      message_count: 11
  custom_data: null
  ros_distro: jazzy

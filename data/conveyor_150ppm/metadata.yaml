rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 64410094350
  files:
  - duration:
      nanoseconds: 64410094350
    message_count: 8524
    path: conveyor_150ppm.mcap
    starting_time:
      nanoseconds_since_epoch: 1797366521434244804
  message_count: 8524
  relative_file_paths:
  - conveyor_150ppm.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797366521434244804
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1932
    topic_metadata:
      name: /vision/objects
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: par4_msgs/msg/TrackedObjectArray
      type_description_hash: 
        RIHS01_674b499e858d1c0baa9347567fdcad0c637dc3b485ff5002e38f1a3dfc4b7c36
  - message_count: 6442
    topic_metadata:
      name: /conveyor/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: par4_msgs/msg/ConveyorState
      type_description_hash: 
        RIHS01_9e17680be1ccb56363c0a4a23fdfa085b69c2ce0d906f96930c76250027ffc68
  - message_count: 150
    topic_metadata:
      name: /conveyor_sim/truth
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: par4_msgs/msg/ObjectTruth
      type_description_hash: 
        RIHS01_0a538f97797f1ac03cfab79d07a5bdb6ebdb41533d96f9c2004ea91727eae5c7
  version: 9

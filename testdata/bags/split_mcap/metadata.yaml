rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 266666664
  files:
  - duration:
      nanoseconds: 133333332
    message_count: 3
    path: split_mcap_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000004000000
  - duration:
      nanoseconds: 66666666
    message_count: 2
    path: split_mcap_1.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000203999998
  message_count: 5
  relative_file_paths:
  - split_mcap_0.mcap
  - split_mcap_1.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765000000004000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 5
    topic_metadata:
      name: /camera/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  version: 9

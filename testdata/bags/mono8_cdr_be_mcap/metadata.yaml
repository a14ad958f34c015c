rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 66666666
  files:
  - duration:
      nanoseconds: 66666666
    message_count: 2
    path: mono8_cdr_be_mcap.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000004000000
  message_count: 2
  relative_file_paths:
  - mono8_cdr_be_mcap.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765000000004000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2
    topic_metadata:
      name: /camera/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  version: 9

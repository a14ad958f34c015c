rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 266666664
  files:
  - duration:
      nanoseconds: 266666664
    message_count: 5
    path: mono8_db3.db3
    starting_time:
      nanoseconds_since_epoch: 1765000000004000000
  message_count: 5
  relative_file_paths:
  - mono8_db3.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765000000004000000
  storage_identifier: sqlite3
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

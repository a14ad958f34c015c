# Parameters of `fiber-ends node`, with their defaults.
# Use: fiber-ends node --ros-args --params-file launch-config/fiber_ends.params.yaml
# Every value can also be read and changed at run time with `ros2 param get/set`
# (except those marked "start-up only"); an invalid value is refused with a reason.
/**:
  ros__parameters:
    detector:
      # Fiber polarity: auto (the minority class after Otsu), dark or light.
      polarity: auto
      # Side of the median window estimating the background (paper section 3.5
      # used 50 for wet images); 0 turns background correction off.
      median_window: 0
      # Objects whose ellipse major axis is under this fraction of the largest
      # are dropped (paper section 3.1), in [0, 1].
      min_major_axis_ratio: 0.3
      # Objects with fewer pixels are dropped before the ratio rule.
      min_object_pixels: 0
      # End selection method: paper.
      method: paper

    # Input sensor_msgs/Image topic (start-up only).
    image_topic: /camera/image_raw
    # Also subscribe <image_topic>/compressed, sensor_msgs/CompressedImage png or jpeg (start-up only).
    subscribe_compressed: false
    # Output fiber_ends_msgs/FiberEndpoints topic, reliable + transient local (start-up only).
    endpoints_topic: /fiber_ends/endpoints
    # Overlay of the detection, sensor_msgs/Image rgb8 (start-up only).
    debug_image_topic: /fiber_ends/debug_image
    # Publish the overlay (costs a few ms per frame).
    publish_debug_image: false
    # Scale of the debug image, in (0, 1]. 0.5 keeps a 1600x1200 overlay at 1.4 MB:
    # larger reliable samples from this node did not reach rclpy (Fast DDS) subscribers.
    debug_image_scale: 0.5
    # PixelToStage service name (start-up only).
    pixel_to_stage_service: /fiber_ends/pixel_to_stage
    # Frame of the published ends when a calibration is active: its table frame or
    # one of its gripper frames.
    output_frame: xy_table
    # Calibration file (see calibration.example.yaml); empty = none: ends are then
    # pixels x meters_per_pixel in frame camera_pixels_scaled. A file that does not
    # load is refused: at start-up the node then runs without calibration and logs
    # an error; at run time the set is refused and the active calibration kept.
    calibration_file: ""
    # Named calibration within the file (e.g. a zoom setting); empty = the file's default.
    calibration_name: ""
    # The XY table's current position [x, y, z] in meters (table frame); [] = the
    # calibration's reference position. Published ends follow the table's moves.
    table_position: []
    # geometry_msgs/PointStamped topic with the table position; its newest
    # message overrides table_position. Empty = none (start-up only).
    table_position_topic: ""
    # Whether /fiber_ends/set_calibration may fit and activate a calibration
    # (start-up only). Off in production cells.
    allow_calibration_updates: false
    # SetCalibration / GetCalibration service names (start-up only).
    set_calibration_service: /fiber_ends/set_calibration
    get_calibration_service: /fiber_ends/get_calibration
    # Scale of the ends without a calibration, meters per pixel.
    meters_per_pixel: 1.0e-6
    # Larger images (width x height) are refused before anything is allocated.
    max_image_pixels: 67108864

# fiber-ends calibration file (example).
#
# Maps image pixels to the XY-table frame and to gripper frames. Written by
# `fiber-ends calibrate POINTS.csv --model homography --name zoom_1x --out FILE`,
# which rewrites the whole file (comments are not kept; the previous version is
# kept as FILE.bak). Every calibration in the file is checked when it is loaded;
# one failing check refuses the whole file.
#
# Units: meters, radians, pixels. Pixel (0, 0) is the centre of the top-left
# pixel, x to the right, y down (as in sensor_msgs/Image).

# Which calibration is used when none is named (e.g. the current zoom setting).
# May be left out when the file holds exactly one calibration.
active: zoom_1x

# Bounds every calibration must stay within (all optional; these are the defaults).
limits:
  # Local scale anywhere in the image, m/px. Derived from the reference camera:
  # 4.4 um sensor pixels (Sony XCD-U100, 1600x1200) behind 0.23x-3.5x total
  # magnification give 1.257 um/px to 19.13 um/px on the table; the defaults
  # allow a factor 2 beyond both ends.
  min_meters_per_pixel: 6.285714285714286e-7
  max_meters_per_pixel: 3.8260869565217395e-5
  # sigma_max / sigma_min of the map with pixels and table points each
  # Hartley-normalised: 1 for a similarity; larger means a direction is squeezed.
  max_condition_number: 10.0
  # Largest image-side residual of a recorded fit, px (null: no limit).
  max_residual_px: 2.0

calibrations:
  zoom_1x:
    description: Navitar zoom at 1x, homography with lens distortion
    # Name of the table frame (the frame_id published with table coordinates).
    table_frame: xy_table
    # z of the table surface in the table frame.
    table_height: 0.0
    # The XY table's own position reading while the points were measured. With
    # the table at position P, a pixel's table coordinates are
    #   (station mapping) - (P - reference_table_position)
    # so a fiber lying on the table keeps its coordinates while the table moves.
    reference_table_position: [0.05, 0.05, 0.0]
    image_size: [1600, 1200]
    # Lens intrinsics and plumb_bob distortion, exactly as the ROS
    # camera_calibration tool writes them (paste its ost.yaml here). Optional:
    # without it, pixels go into the plane map as they are.
    camera:
      image_width: 1600
      image_height: 1200
      camera_name: xcd_u100
      camera_matrix:
        rows: 3
        cols: 3
        data: [9000.0, 0.0, 805.0, 0.0, 9000.0, 596.0, 0.0, 0.0, 1.0]
      distortion_model: plumb_bob
      distortion_coefficients:
        rows: 1
        cols: 5
        data: [-0.12, 0.8, 0.0002, -0.0001, 0.0]
    # homography | affine | similarity
    model: homography
    # Row-major 3x3: undistorted pixel (u, v, 1) -> table (X, Y, W) in meters,
    # divided by W, at the reference table position. This one: 4.8 um/px,
    # rotated 2 degrees, table y up while image y runs down, slightly tilted,
    # and the image centre (800, 600) on table (1 mm, 2 mm).
    pixel_to_table:
      - [4.791205136622296e-6, 1.7192070897402804e-7, -2.935416534682253e-3]
      - [1.7700220796430484e-7, -4.804189437535885e-6, 4.742311896150087e-3]
      - [2.0e-6, -1.5e-6, 1.0]
    # Gripper frames: the pose of each gripper in the table frame, as a tf
    # transform from the table frame (parent) to the gripper (child). A point p
    # in table coordinates is pose^-1 * p in gripper coordinates.
    frames:
      gripper_1:
        # station (default): fixed like the camera, pose given at the reference
        # table position; table: carried by the table.
        mounted_on: station
        # Origin at table (3 mm, 2.5 mm), 1 mm above the surface.
        translation: [0.003, 0.0025, 0.001]
        # Roll, pitch, yaw about the fixed x, y, z axes (ROS setRPY): turned half round.
        rotation: { rpy: [0.0, 0.0, 3.141592653589793] }
      gripper_2:
        mounted_on: table
        translation: [-0.002, 0.0015, 0.0005]
        # [x, y, z, w] as in geometry_msgs/Quaternion: 90 degrees about z.
        rotation: { quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476] }
    # A fitted calibration also carries `fit:` with its points ([px, py, tx, ty]),
    # outliers and residuals; they are recomputed and checked at load.

  zoom_3x:
    description: Navitar zoom at 3.5x, similarity from a few points
    reference_table_position: [0.05, 0.05, 0.0]
    model: similarity
    # 1.26 um/px, mirrored (image y down, table y up), image centre on table (1 mm, 2 mm).
    pixel_to_table:
      - [1.26e-6, 0.0, -8.0e-6]
      - [0.0, -1.26e-6, 2.756e-3]
      - [0.0, 0.0, 1.0]

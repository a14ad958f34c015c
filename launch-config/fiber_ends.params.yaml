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
      # (Paper method only; the graph method judges objects by graph.min_fiber_length_px.)
      # Objects with fewer pixels are dropped before the ratio rule.
      min_object_pixels: 0
      # End selection method: paper (the paper's principal-axis rule) or graph
      # (longest geodesic path of the pruned skeleton graph, with entanglement
      # flags; settings below).
      method: graph
      # Settings of the graph method; widths are local fiber widths.
      graph:
        # End branches shorter than this many widths are fibril tails, pruned.
        spur_factor: 1.5
        # At a junction meeting only end branches shorter than this many widths, the
        # straightest is the end and the others are tails.
        tip_fork_max_widths: 4.0
        # Widths of centreline taken off each end before tip extension.
        tip_trim_widths: 0.5
        # Widths of centreline the end tangent is fitted over (at least 3 px).
        tangent_fit_widths: 1.5
        # A tip is extended to the mask edge by at most this many widths plus 2 px,
        # and from there into a faint tip by at most this many widths again.
        max_tip_extension_widths: 1.5
        # A branch at least this many widths long is a strand (for entanglement).
        strand_min_widths: 2.5
        # End branches thinner than this fraction of the median width are fibrils.
        fibril_width_ratio: 0.6
        # Fibril end branches shorter than this many widths are pruned.
        fibril_max_widths: 8.0
        # Junctions closer than this many junction widths are one crossing.
        junction_merge_widths: 2.0
        # Area above this multiple of width x (length + width): more than one fiber.
        max_area_ratio: 2.0
        # Largest turn through a junction of branches of the same fiber, degrees.
        crossing_max_turn_deg: 35.0
        # Half-length of the chords compared to find kinks, px.
        kink_window_px: 6.0
        # Sharper direction changes are kinks, degrees.
        kink_angle_deg: 45.0
        # Spacing of the width profile along the centreline, px.
        width_profile_step_px: 5.0
        # Grasp points lie this far inward from each end, px.
        grasp_offset_px: 20.0
        # Radius around a grasp point that must be free of other objects, px.
        clearance_radius_px: 12.0
        # Shorter fibers are not graspable, px.
        min_graspable_length_px: 60.0
        # The same three in micrometers; when non-zero they replace the pixel
        # settings, converted with the node's scale (the active calibration's, else
        # meters_per_pixel). 0 = use the pixel setting.
        grasp_offset_um: 0.0
        clearance_radius_um: 0.0
        min_graspable_length_um: 0.0
        # Objects shorter than this (contour length, micrometers at the node's scale)
        # are fines or debris and are not reported (ISO 16065-2: 0.2 mm); 0 = keep all.
        min_fiber_length_um: 200.0
        # Objects narrower than this (mean width, micrometers at the node's scale) are
        # lines (meniscus edges, scratches, loose fibrils), not fibers; 0 = keep all.
        min_fiber_width_um: 6.0
        # Stretches of the mask narrower than this (micrometers at the node's scale)
        # and longer than 8 times it are lines (water-film and droplet edges) and are
        # cut out before the objects are labelled; 0 = cut nothing.
        line_width_um: 7.0
        # Stretches narrower than this that leave a fiber at an angle and run on to
        # another fiber or to the border are lines too (wider meniscus lines and
        # droplet rims); stretches with a free end are kept; 0 = cut nothing.
        joining_line_width_um: 12.0
        # Hysteresis for faint fibers: pixels this fraction of the way from the
        # background level to Otsu's join the Otsu pixels they touch; 0 = off.
        hysteresis_weak_fraction: 0.0
        # Ends this close to the image edge are border ends, px.
        border_margin_px: 2.0
        # Objects with a shorter centreline are fines or debris, px (the graph method's
        # replacement for the ratio rule above).
        min_fiber_length_px: 40.0
        # Objects shorter than this many mean widths are blobs (trash, dust).
        min_aspect_ratio: 3.0
        # Flat-field correct automatically when the lighting is measurably uneven.
        auto_background: true
        # Join two objects whose ends face each other across a crack narrower than the fiber.
        bridge_cracks: true
        # Dark fibers: take the light that specular glints add off the image first.
        remove_glare: true
        # Relative background range (max - min) / max above which it is corrected.
        uneven_lighting_threshold: 0.02
        # Otsu closer to the background than this many noise deviations: faint fibers,
        # found by hysteresis on the smoothed image.
        faint_separation_sigmas: 6.0
        # Faint mode: seeds are this many smoothed-noise deviations from the background.
        faint_seed_sigmas: 5.0
        # Faint mode: connected pixels this many deviations from the background join them.
        faint_grow_sigmas: 4.5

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

# The fibers found in one camera image. One message per processed frame, also
# when no fiber is found (then `fibers` is empty).

# stamp: copied from the source image. frame_id: the frame of every `ends`
# point: the output frame (e.g. `xy_table`, or a gripper frame), or
# `camera_pixels_scaled` when no calibration is loaded (pixels * meters_per_pixel).
std_msgs/Header header

# frame_id of the source image's header.
string image_frame_id

# Size of the source image in pixels.
uint32 image_width
uint32 image_height

# XY-table position the stage coordinates were computed for (meters, table frame);
# zero when no calibration is active.
geometry_msgs/Point table_position

# Name of the active calibration; empty when none (then frame_id is `camera_pixels_scaled`).
string calibration_name

# Otsu threshold level used for this image, in [0, 1].
float64 threshold

# The fibers, in detector order.
Fiber[] fibers

# Wall time spent converting the image and running the detector.
builtin_interfaces/Duration processing_time

# Frames received and frames dropped unprocessed (a newer one arrived first)
# since the node started.
uint64 frames_received
uint64 frames_dropped

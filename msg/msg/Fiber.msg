# One detected paper fiber: its two ends, in the output frame and in pixels.

# Bits of `flags`. A planner must check them before trusting `ends`.
# The object touches the image border: an end may be cut off.
uint32 TOUCHES_BORDER = 1
# The skeleton has fewer than two endpoints (a loop, or a single pixel); see `end_count`.
uint32 SINGLE_ENDPOINT = 2
# The fiber is entangled with others: its ends may belong to another fiber.
uint32 ENTANGLED = 4
# The fiber crosses another fiber (overlapping objects).
uint32 CROSSING = 8
# An end lies at the image edge, so the fiber is cut there (TOUCHES_BORDER is set too).
uint32 BORDER_END = 16
# Bits 5..31 are reserved for future detector methods.

# Index of the fiber in this message, 0-based (the detector's raster order).
uint32 id

# The two ends, meters, in the frame of the enclosing message's header
# (pixels times meters_per_pixel when that frame is `camera_pixels_scaled`).
geometry_msgs/Point[2] ends

# The two ends in image pixels: x to the right, y down, pixel centers at integers; z = 0.
geometry_msgs/Point[2] ends_px

# How many entries of `ends` / `ends_px` are valid: 2 normally, 1 or 0 with SINGLE_ENDPOINT
# (unused entries are NaN).
uint8 end_count

# Bitwise OR of the flag constants above.
uint32 flags

# Skeleton length along the fiber in pixels; NaN when unknown.
float64 length_px

# Skeleton length in meters in the output frame; NaN when unknown (no scale).
float64 length

# Mean width in pixels (object area / skeleton length); NaN when unknown.
float64 width_px

# Mean width in meters in the output frame; NaN when unknown.
float64 width

# Pixels of the (hole-filled) object.
uint32 pixel_count

# What follows comes from the graph method; with a method that does not provide it
# (the paper's), numbers are NaN, arrays empty, flags false and kink_count -1.

# Per end, same order as `ends`: true when that end lies on the image border, so it is
# where the fiber is cut, not a fiber end (BORDER_END is set when either is).
bool[2] border_ends

# A grasp point near each end, same order as `ends`: 2 entries, or none.
GraspPoint[] grasp_points

# Length along the centreline from end to end: pixels, and meters in the output frame.
float64 contour_length_px
float64 contour_length

# Straight distance between the two ends: pixels, and meters.
float64 end_to_end_px
float64 end_to_end

# Mean of the width profile: pixels, and meters.
float64 mean_width_px
float64 mean_width

# Width (twice the distance to the background) at equal steps along the centreline
# (the graph.width_profile_step_px setting): pixels, and meters (same length).
float64[] width_profile_px
float64[] width_profile

# contour_length / end_to_end - 1: 0 for a straight fiber (the same in pixels and meters).
float64 curl_index

# Number of sharp local changes of direction along the centreline; -1 when unknown.
int32 kink_count

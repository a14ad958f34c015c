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

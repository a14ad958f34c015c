# A place to grip a fiber near one of its ends (graph method).

# On the centreline, the configured grasp offset inward from the end; meters, in the
# frame of the enclosing FiberEndpoints header (NaN when it cannot be mapped).
geometry_msgs/Point position

# The same point in image pixels: x to the right, y down, pixel centers at integers; z = 0.
geometry_msgs/Point position_px

# Unit direction of the fiber at the grasp point, pointing towards its end, in the frame
# of `position` (NaN when it cannot be mapped).
geometry_msgs/Vector3 direction

# The same direction in the image (x right, y down); z = 0.
geometry_msgs/Vector3 direction_px

# True when a gripper may take the fiber here: the clearance circle (the gripper jaws)
# around the point is free of other objects and inside the image, the fiber is not
# entangled, this end is not cut by the image border, and the fiber is long enough.
bool graspable

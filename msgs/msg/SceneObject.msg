# A rigid scene object as collision geometry: a set of primitives rigidly attached to a
# body frame (as in moveit_msgs/CollisionObject). Articulated parts are separate objects.

uint8 ATTACHED_NONE=0
uint8 ATTACHED_LEFT=1
uint8 ATTACHED_RIGHT=2

# Unique name within the scene, e.g. "tray", "drawer_body", "drawer_handle".
string name
# Body frame pose in world, metres, quaternion xyzw.
geometry_msgs/Pose pose
# Collision primitives (BOX: full extents in m, SPHERE: radius m, CYLINDER: height, radius m).
shape_msgs/SolidPrimitive[] primitives
# Pose of each primitive in the body frame, metres, quaternion xyzw; same length as primitives.
geometry_msgs/Pose[] primitive_poses
# Which hand holds the object (ATTACHED_*): held objects move with that hand when planning.
uint8 attached_to

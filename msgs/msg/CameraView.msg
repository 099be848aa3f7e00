# One posed RGB-D view from a named camera, captured at the Observation's stamp.

# Camera name: front, left_shoulder, right_shoulder, left_wrist or right_wrist.
string name
# Colour image, encoding rgb8, height x width pixels.
sensor_msgs/Image rgb
# Depth along the optical axis, encoding 32FC1, metres, finite; same size as rgb.
sensor_msgs/Image depth
# Pinhole intrinsics (k, p in pixels) of the optical frame; width/height match the images.
sensor_msgs/CameraInfo info
# Optical-frame pose in world (x right, y down, z forward), metres, quaternion xyzw.
geometry_msgs/Pose pose

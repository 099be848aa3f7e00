# Everything one policy step needs, captured with the arms at rest, so no time sync is needed.

# stamp: simulation (or robot) time of capture; frame_id: "world".
std_msgs/Header header
# Episode identifier returned by reset_episode.
string episode_id
# Keypose step within the episode: 0 right after reset, +1 after each executed trajectory.
uint32 step
# Task name and variation index (for logging and evaluation; the policy reads instruction).
string task
uint32 variation
# Natural-language instruction of this episode.
string instruction
# The posed RGB-D views, in the order front, left_shoulder, right_shoulder, left_wrist, right_wrist.
CameraView[] cameras
# Both arms and fingers: positions rad (arm) / m (finger), velocities rad/s or m/s; left first.
sensor_msgs/JointState joint_state
# Tool-centre-point poses in world, metres, quaternion xyzw.
geometry_msgs/Pose left_ee_pose
geometry_msgs/Pose right_ee_pose
# Gripper states: true = open.
bool left_open
bool right_open
# Scene objects for the planner's collision world (poses in world).
SceneObject[] objects

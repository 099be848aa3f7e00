# The next pair of end-effector keyposes predicted for one Observation.

# stamp: time of prediction; frame_id: "world".
std_msgs/Header header
# The Observation this answers: its episode_id and step.
string episode_id
uint32 step
# Target tool-centre-point poses in world, metres, quaternion xyzw.
geometry_msgs/Pose left_pose
geometry_msgs/Pose right_pose
# Gripper command at the keypose: true = open.
bool left_open
bool right_open
# PerAct2 action-space flag per arm: plan without collision checks for that arm's approach.
bool left_ignore_collision
bool right_ignore_collision
# Name of the policy that produced it, e.g. "bi3d_diffuser_actor", "peract2", "expert".
string policy_name

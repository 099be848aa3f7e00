# Health of bi3d_policy_node and the outcome of its latest prediction (transient local).

uint8 STATE_UNCONFIGURED=0
uint8 STATE_READY=1
uint8 STATE_ERROR=2

uint16 NONE=0
uint16 BAD_OBSERVATION=1
uint16 MISSING_CHECKPOINT=2
uint16 INVALID_CHECKPOINT=3
uint16 INFERENCE_FAILED=4
uint16 UNKNOWN=99

# stamp: time of this status.
std_msgs/Header header
# Node state (STATE_*).
uint8 state
# Name of the loaded policy, empty when none.
string policy_name
# Path of the loaded checkpoint, empty when none.
string checkpoint
# The Observation (episode_id, step) this status answers, empty when none.
string episode_id
uint32 step
# One of the error constants above; NONE on success.
uint16 error_code
# Human-readable detail.
string error_msg
# Wall time of the latest prediction, seconds.
float64 inference_time

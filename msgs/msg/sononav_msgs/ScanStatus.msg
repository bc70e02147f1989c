# State of the dual-agent coordinator.

uint8 STATE_IDLE=0
uint8 STATE_NAVIGATING=1
uint8 STATE_WAITING_FOR_ARRIVAL=2
uint8 STATE_REPOSITIONING=3
uint8 STATE_GOING_TO_CANDIDATE=4
uint8 STATE_SUCCEEDED=5
uint8 STATE_FAILED=6
uint8 STATE_HOLDING=7

std_msgs/Header header

# Target view: psl, psap or tsp (empty when idle).
string view
uint8 state
# Human-readable state, and the reason for a hold or failure.
string detail

# RL steps taken in this acquisition.
uint32 step
# Current hierarchical step sizes [m] and [rad].
float64 step_translation
float64 step_rotation
# Number of candidate poses recorded.
uint32 candidates

# Latest measured probe pose (world_from_probe).
geometry_msgs/Pose probe_pose

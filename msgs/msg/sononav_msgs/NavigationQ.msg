# Q-values of the navigation policy (SonoQNet) for one observation.

# Action primitives, in the order of q_values (probe-centric, DESIGN.md §4).
uint8 ACTION_TRANSLATE_X_POS=0
uint8 ACTION_TRANSLATE_X_NEG=1
uint8 ACTION_TRANSLATE_Y_POS=2
uint8 ACTION_TRANSLATE_Y_NEG=3
uint8 ACTION_ROTATE_X_POS=4
uint8 ACTION_ROTATE_X_NEG=5
uint8 ACTION_ROTATE_Y_POS=6
uint8 ACTION_ROTATE_Y_NEG=7
uint8 ACTION_ROTATE_Z_POS=8
uint8 ACTION_ROTATE_Z_NEG=9

# stamp = the stamp of the newest image in the observation stack.
std_msgs/Header header

float32[10] q_values
# Index of the chosen action (argmax of q_values unless exploring).
uint8 action

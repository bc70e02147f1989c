# View classifier output for one image.

uint8 PSL=0
uint8 PSAP=1
uint8 TSP=2
uint8 BACKGROUND=3

# stamp = the stamp of the classified image.
std_msgs/Header header

# Softmax probabilities of PSL, PSAP, TSP, background (sum to 1).
float32[4] probabilities
# Index of the most probable class.
uint8 predicted

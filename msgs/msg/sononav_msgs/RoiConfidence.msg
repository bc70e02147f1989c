# Mean confidence in each of the 8 candidate ROIs of the acoustic-shadow reward.
# ROI k: height 80 px, width 80 + 20 * (k / 2) px, top offset 10 px (k even) or 20 px (k odd),
# horizontally centred on the 150x150 policy image. ROI 0 serves PSL, ROI 1 PSAP and TSP.

# stamp = the stamp of the image the map was computed from.
std_msgs/Header header

float32[8] means

# A twist with reference coordinate frame and timestamp

std_msgs/Header header
Twist twist

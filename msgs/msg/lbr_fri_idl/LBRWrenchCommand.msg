# Wrench-overlay command for FRI in Cartesian-impedance mode, as lbr-stack's lbr_fri_idl defines it.
#
#  * joint_position [rad]
#  * wrench [N, Nm]: force x, y, z then torque x, y, z, in the tool frame

float64[7] joint_position
float64[6] wrench

# Joint-position command for FRI, as lbr-stack's lbr_fri_idl defines it.
#
#  * joint_position [rad]

float64[7] joint_position

//! lbr_fri_idl: the KUKA FRI state and command messages of lbr-stack, field for field.

use serde::{Deserialize, Serialize};

/// Robot state as lbr_state_broadcaster publishes it (joint values in rad, torques in Nm).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LBRState {
    pub sample_time: f64,
    pub session_state: i8,
    pub connection_quality: i8,
    pub safety_state: i8,
    pub operation_mode: i8,
    pub drive_state: i8,
    pub client_command_mode: i8,
    pub overlay_type: i8,
    pub control_mode: i8,
    pub time_stamp_sec: u32,
    pub time_stamp_nano_sec: u32,
    pub measured_joint_position: [f64; 7],
    pub measured_torque: [f64; 7],
    pub commanded_torque: [f64; 7],
    pub external_torque: [f64; 7],
    pub ipo_joint_position: [f64; 7],
    pub tracking_performance: f64,
}

/// Joint positions [rad] plus a wrench overlay [N, Nm] (force xyz, torque xyz).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LBRWrenchCommand {
    pub joint_position: [f64; 7],
    pub wrench: [f64; 6],
}

/// Joint positions [rad].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LBRJointPositionCommand {
    pub joint_position: [f64; 7],
}

crate::ros_message!(LBRState, "lbr_fri_idl", "LBRState");
crate::ros_message!(LBRWrenchCommand, "lbr_fri_idl", "LBRWrenchCommand");
crate::ros_message!(LBRJointPositionCommand, "lbr_fri_idl", "LBRJointPositionCommand");

//! What the commander's tests share: a probe-down arm pose and the robot's state message.

#![allow(dead_code)]

use impedance_command::guard::fri;
use sononav_kinematics::{Chain, Joints, Mat3, Pose};
use sononav_msgs::lbr_fri_idl::LBRState;

/// A probe pointing down over the patient area, in joint space.
pub fn probe_down(c: &Chain) -> Joints {
    let target = Pose::new(Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]), [0.45, 0.0, 0.15]);
    c.ik(&target, &[0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0], &Default::default()).unwrap()
}

/// A commanding wrench session's state of joints `q`, stamped `stamp_ns`.
pub fn state(q: Joints, stamp_ns: i64) -> LBRState {
    LBRState {
        sample_time: 0.002,
        session_state: fri::COMMANDING_ACTIVE,
        client_command_mode: fri::WRENCH,
        safety_state: fri::NORMAL_OPERATION,
        time_stamp_sec: (stamp_ns / 1_000_000_000) as u32,
        time_stamp_nano_sec: (stamp_ns % 1_000_000_000) as u32,
        measured_joint_position: q,
        ..Default::default()
    }
}

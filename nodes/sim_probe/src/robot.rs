//! The simulated iiwa of sim_probe's robot mode: `/lbr/command/wrench` joint positions pass
//! through a first-order lag (the robot's position controller); the probe at the end of the
//! chain is kept in skin contact along world z, as the soft z axis of the Cartesian impedance
//! (50 N/m) with the contact force would; the measured joints are those of the contact pose.

use crate::geom::Pose;
use crate::kinematics::ProbeKinematics;
use sononav_kinematics::{Chain, IkParams, Joints};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    #[error("command rejected by the simulated robot: {0}")]
    Command(String),
    #[error("no joint configuration reaches the initial probe pose: {0}")]
    Unreachable(String),
}

pub struct SimRobot {
    pub chain: Chain,
    kin: ProbeKinematics,
    /// Joint setpoint the lag follows.
    target: Joints,
    /// Position-controlled joints (before contact).
    q: Joints,
    /// Joints of the contact pose (what `/lbr/state` reports).
    measured: Joints,
    /// Time constant of the joint position lag (s).
    pub tau_s: f64,
}

/// A configuration with the flange pointing down in front of the robot (IK seed).
pub const PROBE_DOWN_SEED: Joints = [0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0];

impl SimRobot {
    /// Starts with the probe at `initial` (put on the skin).
    pub fn new(chain: Chain, kin: ProbeKinematics, initial: &Pose) -> Result<SimRobot, RobotError> {
        let start = kin.on_skin(initial);
        let q = chain
            .ik(&start, &PROBE_DOWN_SEED, &IkParams::default())
            .map_err(|e| RobotError::Unreachable(e.to_string()))?;
        Ok(SimRobot { chain, kin, target: q, q, measured: q, tau_s: 0.02 })
    }

    pub fn command(&mut self, cmd: &LBRWrenchCommand) -> Result<(), RobotError> {
        let q = cmd.joint_position;
        if q.iter().chain(&cmd.wrench).any(|v| !v.is_finite()) {
            return Err(RobotError::Command("non-finite value".into()));
        }
        if !self.chain.within_limits(&q) {
            return Err(RobotError::Command(format!("joints {q:?} outside the limits")));
        }
        self.target = q;
        Ok(())
    }

    /// Advances the lag by `dt` seconds and re-establishes skin contact.
    pub fn step(&mut self, dt: f64) {
        let a = 1.0 - (-dt / self.tau_s).exp();
        for i in 0..7 {
            self.q[i] += a * (self.target[i] - self.q[i]);
        }
        let contact = self.probe_pose_of(&self.q);
        if let Ok(m) = self.chain.ik(&contact, &self.measured, &IkParams::default()) {
            self.measured = m;
        }
    }

    fn probe_pose_of(&self, q: &Joints) -> Pose {
        let p = self.chain.fk(q);
        let (x, y) = (p.translation[0], p.translation[1]);
        Pose { rotation: p.rotation, translation: [x, y, self.kin.skin.height(x, y)] }
    }

    /// The probe pose in contact (where the image is taken).
    pub fn probe_pose(&self) -> Pose {
        self.chain.fk(&self.measured)
    }

    pub fn measured(&self) -> Joints {
        self.measured
    }

    /// `/lbr/state` as lbr_state_broadcaster publishes it (the fields sononav uses filled).
    pub fn state(&self, stamp_ns: i64) -> LBRState {
        LBRState {
            sample_time: 0.002,
            session_state: 4, // COMMANDING_ACTIVE
            connection_quality: 3,
            safety_state: 0,
            operation_mode: 0,
            drive_state: 1,
            client_command_mode: 3, // WRENCH
            overlay_type: 1,
            control_mode: 2, // CARTESIAN_IMPEDANCE
            time_stamp_sec: (stamp_ns / 1_000_000_000) as u32,
            time_stamp_nano_sec: (stamp_ns % 1_000_000_000) as u32,
            measured_joint_position: self.measured,
            ipo_joint_position: self.target,
            ..Default::default()
        }
    }
}

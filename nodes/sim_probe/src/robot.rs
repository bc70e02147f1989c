//! The simulated iiwa of sim_probe's robot mode: `/lbr/command/wrench` joint positions pass
//! through a first-order lag (the robot's position controller) and set the impedance
//! equilibrium; the commanded wrench displaces the probe from it by f / k per world axis
//! (Cartesian stiffness k, default 2000/2000/50 N/m), and the skin stops it: the probe rests
//! on the skin unless the equilibrium is more than f_z / k_z above it. The measured joints
//! are those of the resulting pose.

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
    /// Cartesian stiffness along world x, y, z (N/m).
    pub stiffness: [f64; 3],
    /// Commanded force in the world frame (N).
    force: [f64; 3],
    /// The skin's reaction on the probe in the world frame (N): what the robot's torque
    /// sensors measure as external.
    reaction: [f64; 3],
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
        Ok(SimRobot {
            chain,
            kin,
            target: q,
            q,
            measured: q,
            tau_s: 0.02,
            stiffness: [2000.0, 2000.0, 50.0],
            force: [0.0; 3],
            reaction: [0.0; 3],
        })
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
        // The wrench is in the flange frame.
        let flange = self.chain.fk_flange(&self.measured);
        self.force = flange.rotation.apply([cmd.wrench[0], cmd.wrench[1], cmd.wrench[2]]);
        Ok(())
    }

    /// Advances the lag by `dt` seconds and re-establishes skin contact.
    pub fn step(&mut self, dt: f64) {
        let a = 1.0 - (-dt / self.tau_s).exp();
        for i in 0..7 {
            self.q[i] += a * (self.target[i] - self.q[i]);
        }
        let contact = self.probe_pose_of(&self.q);
        // The skin pushes back along z by the stiffness times how far below it the equilibrium is.
        let eq_z = self.chain.fk(&self.q).translation[2] + self.force[2] / self.stiffness[2];
        self.reaction = [0.0, 0.0, self.stiffness[2] * (contact.translation[2] - eq_z).max(0.0)];
        // Seeded from the last contact joints, a few iterations track the contact pose; an
        // unreachable one keeps the last joints instead of spinning 300 iterations at 200 Hz
        // (which starved the node of time and stalled /lbr/state for seconds).
        let quick = IkParams { max_iterations: 40, ..IkParams::default() };
        if let Ok(m) = self.chain.ik(&contact, &self.measured, &quick) {
            self.measured = m;
        }
    }

    fn probe_pose_of(&self, q: &Joints) -> Pose {
        let p = self.chain.fk(q);
        let k = self.stiffness;
        let eq = [0, 1, 2].map(|i| p.translation[i] + self.force[i] / k[i]);
        let (x, y) = self.kin.skin.clamp(eq[0], eq[1]);
        // The skin stops the probe; above it the probe hangs at the displaced equilibrium.
        let z = eq[2].max(self.kin.skin.height(x, y));
        Pose { rotation: p.rotation, translation: [x, y, z] }
    }

    /// τ_ext = Jᵀ [F; 0]: the joint torques the skin's reaction at the probe tip causes.
    pub fn external_torque(&self) -> [f64; 7] {
        let j = self.chain.jacobian(&self.measured);
        std::array::from_fn(|i| (0..3).map(|r| j[r][i] * self.reaction[r]).sum())
    }

    /// The skin's reaction on the probe (world frame, N).
    pub fn reaction(&self) -> [f64; 3] {
        self.reaction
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
            client_command_mode: 2, // WRENCH (FRI EClientCommandMode)
            overlay_type: 1,
            control_mode: 2, // CARTESIAN_IMPEDANCE
            time_stamp_sec: (stamp_ns / 1_000_000_000) as u32,
            time_stamp_nano_sec: (stamp_ns % 1_000_000_000) as u32,
            measured_joint_position: self.measured,
            ipo_joint_position: self.target,
            external_torque: self.external_torque(),
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::{Phantom, PhantomSize, PhantomSpec, StdView};

    #[test]
    fn the_contact_force_against_the_z_stiffness_decides_contact() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let kin = ProbeKinematics::new(ph.skin.clone());
        let psl = ph.view(StdView::Psl);
        let chain = Chain::iiwa7_probe();
        let mut robot = SimRobot::new(chain.clone(), kin.clone(), &psl).unwrap();
        // Equilibrium 5 cm above the skin, 5 N down at 50 N/m: 10 cm of travel, so it touches.
        let mut above = psl;
        above.translation[2] += 0.05;
        let q = chain.ik(&above, &robot.measured(), &IkParams::default()).unwrap();
        let cmd = LBRWrenchCommand { joint_position: q, wrench: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0] };
        robot.command(&cmd).unwrap();
        for _ in 0..200 {
            robot.step(0.005);
        }
        let on = robot.probe_pose();
        assert!((on.translation[2] - kin.skin.height(on.translation[0], on.translation[1])).abs() < 1e-4);
        // Without the force the probe hangs at the equilibrium, off the skin.
        robot.command(&LBRWrenchCommand { joint_position: q, wrench: [0.0; 6] }).unwrap();
        for _ in 0..200 {
            robot.step(0.005);
        }
        let (d, _) = robot.probe_pose().distance(&above);
        assert!(d < 1e-4, "{d}");
        // NaN and out-of-limit commands are refused.
        assert!(robot.command(&LBRWrenchCommand { joint_position: [f64::NAN; 7], wrench: [0.0; 6] }).is_err());
        assert!(robot.command(&LBRWrenchCommand { joint_position: [4.0; 7], wrench: [0.0; 6] }).is_err());
    }
}

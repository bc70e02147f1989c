//! The safety guard, a pure core. Targets are checked before IK (finite, workspace box, tilt,
//! Cartesian step from the measured pose), IK solutions against the joint limits, and every
//! command right before it is sent (finite, joint limits, joint step within the velocity
//! limit at the command rate, wrench bounds). Nothing that fails is ever sent.

use serde::{Deserialize, Serialize};
use sononav_kinematics::{Chain, Joints, Pose};
use sononav_msgs::lbr_fri_idl::LBRWrenchCommand;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GuardConfig {
    /// Probe position box in the robot base frame (m).
    pub workspace_min: [f64; 3],
    pub workspace_max: [f64; 3],
    /// Tilt of the probe axis from vertical (°).
    pub max_tilt_deg: f64,
    /// Largest target jump from the measured probe pose (m, °).
    pub max_step_m: f64,
    pub max_step_deg: f64,
    /// Wrench bounds (N, N·m).
    pub max_force_n: f64,
    pub max_torque_nm: f64,
    /// `/lbr/state` older than this (s) → hold.
    pub state_timeout_s: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        GuardConfig {
            workspace_min: [0.25, -0.35, 0.0],
            workspace_max: [0.75, 0.35, 0.5],
            max_tilt_deg: 30.0,
            max_step_m: 0.08,
            max_step_deg: 45.0,
            max_force_n: 15.0,
            max_torque_nm: 2.0,
            state_timeout_s: 0.1,
        }
    }
}

impl GuardConfig {
    pub fn validate(&self) -> Result<(), String> {
        let ok = (0..3).all(|i| self.workspace_min[i] < self.workspace_max[i])
            && self.max_tilt_deg > 0.0
            && self.max_step_m > 0.0
            && self.max_step_deg > 0.0
            && self.max_force_n >= 0.0
            && self.max_torque_nm >= 0.0
            && self.state_timeout_s > 0.0;
        if ok { Ok(()) } else { Err(format!("invalid guard configuration {self:?}")) }
    }
}

/// Why something was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("non-finite (NaN or infinite) {0}")]
    NonFinite(&'static str),
    #[error("target position {0:?} m is outside the workspace box")]
    Workspace([f64; 3]),
    #[error("target tilt {0:.1}° exceeds the {1:.1}° limit")]
    Tilt(f64, f64),
    #[error("target is {0:.3} m / {1:.1}° from the measured pose (limit {2} m / {3}°)")]
    Step(f64, f64, f64, f64),
    #[error("no inverse-kinematics solution: {0}")]
    Ik(String),
    #[error("joint {0} at {1:.3} rad is outside its limits")]
    JointLimit(usize, f64),
    #[error("joint {0} would move {1:.5} rad in one command (limit {2:.5})")]
    JointStep(usize, f64, f64),
    #[error("wrench {0:?} exceeds the bounds")]
    Wrench([f64; 6]),
    #[error("no /lbr/state yet")]
    NoState,
    #[error("/lbr/state is {0:.3} s old (timeout {1} s): holding")]
    Stale(f64, f64),
}

/// Checks a target probe pose against the measured one.
pub fn check_target(cfg: &GuardConfig, target: &Pose, measured: &Pose) -> Result<(), Reject> {
    if !target.is_finite() {
        return Err(Reject::NonFinite("target pose"));
    }
    let p = target.translation;
    if (0..3).any(|i| p[i] < cfg.workspace_min[i] || p[i] > cfg.workspace_max[i]) {
        return Err(Reject::Workspace(p));
    }
    let tilt = target.tilt().to_degrees();
    if tilt > cfg.max_tilt_deg {
        return Err(Reject::Tilt(tilt, cfg.max_tilt_deg));
    }
    let (d, th) = target.distance(measured);
    if d > cfg.max_step_m || th.to_degrees() > cfg.max_step_deg {
        return Err(Reject::Step(d, th.to_degrees(), cfg.max_step_m, cfg.max_step_deg));
    }
    Ok(())
}

pub fn check_joints(chain: &Chain, q: &Joints) -> Result<(), Reject> {
    for (i, (v, j)) in q.iter().zip(&chain.joints).enumerate() {
        if !v.is_finite() {
            return Err(Reject::NonFinite("joint position"));
        }
        if *v < j.lower || *v > j.upper {
            return Err(Reject::JointLimit(i, *v));
        }
    }
    Ok(())
}

/// The last gate: `cmd` may follow `previous` (the last command sent, or the measured joints)
/// `dt` seconds later without any joint exceeding `fraction` of its velocity limit.
pub fn check_command(
    chain: &Chain,
    cfg: &GuardConfig,
    cmd: &LBRWrenchCommand,
    previous: &Joints,
    dt: f64,
    fraction: f64,
) -> Result<(), Reject> {
    check_joints(chain, &cmd.joint_position)?;
    for (i, (j, (next, prev))) in chain.joints.iter().zip(cmd.joint_position.iter().zip(previous)).enumerate() {
        let step = (next - prev).abs();
        let max = j.velocity * fraction * dt * (1.0 + 1e-9);
        // Written so that a NaN step fails too.
        if step.is_nan() || step > max {
            return Err(Reject::JointStep(i, step, max));
        }
    }
    let w = cmd.wrench;
    if w.iter().any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite("wrench"));
    }
    let f = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    let t = (w[3] * w[3] + w[4] * w[4] + w[5] * w[5]).sqrt();
    if f > cfg.max_force_n || t > cfg.max_torque_nm {
        return Err(Reject::Wrench(w));
    }
    Ok(())
}

//! The safety guard, a pure core. Targets are checked before IK (finite, unit quaternion and
//! frame at the node, workspace box, tilt, Cartesian step from the measured pose), IK
//! solutions against the joint limits, and every outgoing command, holds included, right
//! before it is sent: against the joint limits, against the *measured* joints of a fresh
//! state (one period's velocity budget plus a stated tracking margin), and the wrench against
//! its bounds and its rate of change. Nothing that fails is ever sent.

use serde::{Deserialize, Serialize};
use sononav_kinematics::{Chain, Joints, Pose};
use sononav_msgs::lbr_fri_idl::LBRWrenchCommand;

/// The FRI enumerations LBRState carries (KUKA FRI client SDK `friClientIf.h`, as lbr_fri_idl
/// forwards them).
pub mod fri {
    /// `ESessionState::COMMANDING_ACTIVE`: the only state in which commands are used.
    pub const COMMANDING_ACTIVE: i8 = 4;
    /// `EClientCommandMode::WRENCH`: joint positions plus a wrench overlay.
    pub const WRENCH: i8 = 2;
    /// `ESafetyState::NORMAL_OPERATION`: no safety stop requested.
    pub const NORMAL_OPERATION: i8 = 0;
}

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
    /// Largest change of the commanded force (N/s) and torque (N·m/s): the contact force
    /// ramps on and off instead of stepping.
    pub max_force_rate_n_s: f64,
    pub max_torque_rate_nm_s: f64,
    /// Contact force estimated from the measured external torques above which the node holds
    /// the measured pose and unloads (N).
    pub max_contact_force_n: f64,
    /// How far (rad, per joint) a command may be from the measured joints beyond one period's
    /// velocity budget: the robot's tracking lag and the impedance's displacement in contact.
    pub tracking_margin_rad: f64,
    /// A state older than this by its own stamp (s) → hold; so is a node clock that has not
    /// advanced for this long (a stopped `/clock`).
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
            max_force_rate_n_s: 50.0,
            max_torque_rate_nm_s: 10.0,
            max_contact_force_n: 20.0,
            tracking_margin_rad: 0.03,
            state_timeout_s: 0.1,
        }
    }
}

/// A configuration that cannot be used, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid configuration: {0}")]
pub struct ConfigError(pub String);

impl GuardConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let finite = self.workspace_min.iter().chain(&self.workspace_max).all(|v| v.is_finite());
        let positive = [
            ("max_tilt_deg", self.max_tilt_deg),
            ("max_step_m", self.max_step_m),
            ("max_step_deg", self.max_step_deg),
            ("max_force_rate_n_s", self.max_force_rate_n_s),
            ("max_torque_rate_nm_s", self.max_torque_rate_nm_s),
            ("max_contact_force_n", self.max_contact_force_n),
            ("tracking_margin_rad", self.tracking_margin_rad),
            ("state_timeout_s", self.state_timeout_s),
        ];
        if !finite || (0..3).any(|i| self.workspace_min[i] >= self.workspace_max[i]) {
            return Err(ConfigError(format!(
                "workspace box {:?} … {:?} must be finite and non-empty",
                self.workspace_min, self.workspace_max
            )));
        }
        for (name, v) in positive {
            // Written so that NaN fails too.
            if !(v > 0.0 && v.is_finite()) {
                return Err(ConfigError(format!("guard.{name} = {v} must be positive and finite")));
            }
        }
        for (name, v) in [("max_force_n", self.max_force_n), ("max_torque_nm", self.max_torque_nm)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(ConfigError(format!("guard.{name} = {v} must be ≥ 0 and finite")));
            }
        }
        if self.tracking_margin_rad > 0.2 {
            return Err(ConfigError(format!(
                "guard.tracking_margin_rad = {} rad would let a command run far from the robot (≤ 0.2)",
                self.tracking_margin_rad
            )));
        }
        Ok(())
    }
}

/// Why something was refused or why the node holds: one variant per reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    #[error("non-finite (NaN or infinite) {0}")]
    NonFinite(&'static str),
    #[error("target orientation is not a unit quaternion (norm {0:.6})")]
    NonUnitQuaternion(f64),
    #[error("target frame {0:?} is not the world frame {1:?}")]
    WrongFrame(String, String),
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
    #[error("joint {0} command is {1:.5} rad from the measured joint (limit {2:.5})")]
    Velocity(usize, f64, f64),
    #[error("wrench {0:?} exceeds the bounds")]
    Force([f64; 6]),
    #[error("wrench changes by {0:.3} N / {1:.3} N·m in one period (limit {2:.3} / {3:.3})")]
    ForceRate(f64, f64, f64, f64),
    #[error("estimated contact force {0:.1} N exceeds {1:.1} N: holding and unloading")]
    ExternalForce(f64, f64),
    #[error("no /lbr/state yet")]
    NoState,
    #[error("/lbr/state is {0:.3} s old by its stamp (timeout {1} s): holding")]
    Stale(f64, f64),
    #[error("/lbr/state is stamped {0:.3} s in the future of the node's clock: holding")]
    FutureState(f64),
    #[error("the node's clock has not advanced for {0:.3} s (stopped /clock?): holding")]
    ClockStopped(f64),
    #[error(
        "the robot is not commanding in wrench mode (session_state {0}, client_command_mode {1}, safety_state {2})"
    )]
    NotCommanding(i8, i8, i8),
}

impl Reject {
    /// A target beyond the arm's reach (outside the workspace box, no inverse-kinematics
    /// solution, a joint limit): refused, and the robot stays where it was going. Reported as
    /// `impedance_command: unreachable target: …`, so that the coordinator ends a search there
    /// instead of the goal.
    pub fn is_unreachable(&self) -> bool {
        matches!(self, Reject::Workspace(_) | Reject::Ik(_) | Reject::JointLimit(..))
    }

    /// A hold that ends by itself when the robot's state is fresh again (no state yet, a
    /// stale or future stamp, a stopped clock): the scan may go on afterwards.
    pub fn is_transient(&self) -> bool {
        matches!(self, Reject::NoState | Reject::Stale(..) | Reject::FutureState(_) | Reject::ClockStopped(_))
    }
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

/// How far joint `i` may be from the measured joint in one command: one period's budget at
/// `fraction` of its velocity limit plus the tracking margin.
pub fn joint_allowance(chain: &Chain, cfg: &GuardConfig, i: usize, dt: f64, fraction: f64) -> f64 {
    chain.joints[i].velocity * fraction * dt + cfg.tracking_margin_rad
}

/// The last gate, for every outgoing command: joints within the limits and within
/// [`joint_allowance`] of the measured joints `measured` (of a state the caller has found
/// fresh), the wrench within its bounds and within its rate limit from `previous_wrench`.
pub fn check_command(
    chain: &Chain,
    cfg: &GuardConfig,
    cmd: &LBRWrenchCommand,
    measured: &Joints,
    previous_wrench: &[f64; 6],
    dt: f64,
    fraction: f64,
) -> Result<(), Reject> {
    check_joints(chain, &cmd.joint_position)?;
    for (i, m) in measured.iter().enumerate() {
        let d = (cmd.joint_position[i] - m).abs();
        let max = joint_allowance(chain, cfg, i, dt, fraction) * (1.0 + 1e-9);
        // Written so that a NaN measured joint fails too.
        if d.is_nan() || d > max {
            return Err(Reject::Velocity(i, d, max));
        }
    }
    check_wrench(cfg, &cmd.wrench, previous_wrench, dt)
}

fn norm3(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The wrench against its bounds and against its rate limit from `previous`.
pub fn check_wrench(cfg: &GuardConfig, w: &[f64; 6], previous: &[f64; 6], dt: f64) -> Result<(), Reject> {
    if w.iter().any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite("wrench"));
    }
    if norm3(&w[..3]) > cfg.max_force_n || norm3(&w[3..]) > cfg.max_torque_nm {
        return Err(Reject::Force(*w));
    }
    let d: Vec<f64> = w.iter().zip(previous).map(|(a, b)| a - b).collect();
    let (df, dm) = (norm3(&d[..3]), norm3(&d[3..]));
    let (mf, mm) = (cfg.max_force_rate_n_s * dt * (1.0 + 1e-9), cfg.max_torque_rate_nm_s * dt * (1.0 + 1e-9));
    if df.is_nan() || dm.is_nan() || df > mf || dm > mm {
        return Err(Reject::ForceRate(df, dm, mf, mm));
    }
    Ok(())
}

/// The external wrench at the probe tip (base frame: force N, torque N·m) that explains the
/// measured external joint torques: the least-squares solution of Jᵀ w = τ_ext, with J the
/// probe's 6×7 geometric Jacobian, through the 6×6 normal equations (J Jᵀ) w = J τ.
pub fn external_wrench(chain: &Chain, q: &Joints, tau_ext: &[f64; 7]) -> Option<[f64; 6]> {
    let j = chain.jacobian(q);
    let mut a = [[0.0f64; 7]; 6]; // [J Jᵀ | J τ]
    for r in 0..6 {
        for c in 0..6 {
            a[r][c] = (0..7).map(|k| j[r][k] * j[c][k]).sum();
        }
        a[r][6] = (0..7).map(|k| j[r][k] * tau_ext[k]).sum();
    }
    // Gaussian elimination with partial pivoting; a singular arm gives None.
    for col in 0..6 {
        let p = (col..6).max_by(|x, y| a[*x][col].abs().total_cmp(&a[*y][col].abs()))?;
        // Written so that NaN counts as singular too.
        if a[p][col].abs().partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        a.swap(col, p);
        let pivot = a[col];
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                for (x, pv) in row.iter_mut().zip(&pivot).skip(col) {
                    *x -= f * pv;
                }
            }
        }
    }
    let w: [f64; 6] = std::array::from_fn(|r| a[r][6] / a[r][r]);
    w.iter().all(|v| v.is_finite()).then_some(w)
}

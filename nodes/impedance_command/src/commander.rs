//! The command core: `/lbr/state` and target probe poses in, one LBRWrenchCommand (or a hold)
//! per tick out. A target passes the guard, then IK seeded from the measured joints gives the
//! goal; each tick moves the commanded joints towards it at no more than a fraction of each
//! joint's velocity limit, starting from the *measured* joints whenever the robot and the
//! last command have parted (a restart, a stale period, a lagging arm), and ramps the contact
//! force along the probe axis. Every outgoing command, holds included, passes
//! [`check_command`] against the measured state; a state counts only while it is fresh by its
//! own stamp on the node's clock and the robot reports a commanding wrench session.

use crate::guard::{
    ConfigError, GuardConfig, Reject, check_command, check_joints, check_target, check_wrench, external_wrench, fri,
};
use serde::{Deserialize, Serialize};
use sononav_kinematics::chain::step_towards;
use sononav_kinematics::{Chain, IkParams, Joints, Pose};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CommandConfig {
    /// Command rate (Hz): the driver's, 500 for a 2 ms FRI send period.
    pub rate_hz: f64,
    /// Fraction of each joint's velocity limit the interpolation may use.
    pub velocity_fraction: f64,
    /// Contact force along the probe's +z (into the patient), N.
    pub contact_force_n: f64,
    /// Cartesian stiffness x, y, z (N/m) and damping ratios: set on the robot controller,
    /// mirrored here and used by the simulated robot.
    pub stiffness: [f64; 3],
    pub damping: [f64; 3],
    pub guard: GuardConfig,
}

impl Default for CommandConfig {
    fn default() -> Self {
        CommandConfig {
            rate_hz: 500.0,
            velocity_fraction: 0.5,
            contact_force_n: 5.0,
            stiffness: [2000.0, 2000.0, 50.0],
            damping: [0.7, 0.7, 0.7],
            guard: GuardConfig::default(),
        }
    }
}

impl CommandConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz > 0.0 && self.rate_hz <= 2000.0) {
            return Err(ConfigError(format!("rate_hz {} must be in (0, 2000]", self.rate_hz)));
        }
        if !(self.velocity_fraction > 0.0 && self.velocity_fraction <= 1.0) {
            return Err(ConfigError(format!("velocity_fraction {} must be in (0, 1]", self.velocity_fraction)));
        }
        let limit = self.guard.max_force_n.min(self.guard.max_contact_force_n);
        if !(self.contact_force_n >= 0.0 && self.contact_force_n <= limit) {
            return Err(ConfigError(format!(
                "contact_force_n {} must be in [0, {limit}] (guard.max_force_n and guard.max_contact_force_n)",
                self.contact_force_n
            )));
        }
        if self.stiffness.iter().chain(&self.damping).any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(ConfigError(format!(
                "stiffness {:?} and damping {:?} must be positive",
                self.stiffness, self.damping
            )));
        }
        self.guard.validate()
    }
}

/// What one tick produces.
#[derive(Debug, Clone, PartialEq)]
pub enum Tick {
    /// No measured state yet: nothing is sent.
    Idle,
    Command(LBRWrenchCommand),
    /// Holding: no new motion (the last setpoint when the state cannot be trusted, else the
    /// measured joints), the wrench ramping down; the reason.
    Hold(LBRWrenchCommand, Reject),
    /// Nothing can be sent safely, not even a hold (the reason).
    Silent(Reject),
}

/// What the commander keeps of a `/lbr/state`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Measured {
    q: Joints,
    stamp_ns: i64,
    session: i8,
    mode: i8,
    safety: i8,
    tau_ext: [f64; 7],
}

/// The robot's own stamp of a state (ns).
pub fn state_stamp_ns(s: &LBRState) -> i64 {
    s.time_stamp_sec as i64 * 1_000_000_000 + s.time_stamp_nano_sec as i64
}

pub struct Commander {
    chain: Chain,
    cfg: CommandConfig,
    ik: IkParams,
    state: Option<Measured>,
    /// Joints and wrench last sent (command or hold).
    last_cmd: Option<Joints>,
    last_wrench: [f64; 6],
    goal: Option<Joints>,
    /// Whether the last tick found the state fresh (stale → fresh restarts from measured).
    was_fresh: bool,
    /// Holding for excess contact force until the next accepted target.
    unloaded: bool,
    /// The node clock's last value and the wall time (ns) at which it last advanced.
    clock: Option<(i64, i64)>,
}

impl Commander {
    pub fn new(chain: Chain, cfg: CommandConfig) -> Result<Commander, ConfigError> {
        cfg.validate()?;
        Ok(Commander {
            chain,
            cfg,
            ik: IkParams::default(),
            state: None,
            last_cmd: None,
            last_wrench: [0.0; 6],
            goal: None,
            was_fresh: false,
            unloaded: false,
            clock: None,
        })
    }

    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    pub fn config(&self) -> &CommandConfig {
        &self.cfg
    }

    /// Replaces the configuration through the same validation as at start-up; the rate stays
    /// (the node's timer is built on it).
    pub fn set_config(&mut self, cfg: CommandConfig) -> Result<(), ConfigError> {
        if cfg.rate_hz != self.cfg.rate_hz {
            return Err(ConfigError("rate_hz is fixed while the node runs".into()));
        }
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
    }

    pub fn dt(&self) -> f64 {
        1.0 / self.cfg.rate_hz
    }

    /// A new `/lbr/state`. States older (by their stamp) than the newest are ignored, so a
    /// reordered delivery never moves the measured joints backwards.
    pub fn on_state(&mut self, s: &LBRState) -> Result<(), Reject> {
        check_joints(&self.chain, &s.measured_joint_position)?;
        if s.external_torque.iter().any(|v| !v.is_finite()) {
            return Err(Reject::NonFinite("external torque"));
        }
        let m = Measured {
            q: s.measured_joint_position,
            stamp_ns: state_stamp_ns(s),
            session: s.session_state,
            mode: s.client_command_mode,
            safety: s.safety_state,
            tau_ext: s.external_torque,
        };
        if self.state.is_none_or(|old| m.stamp_ns >= old.stamp_ns) {
            self.state = Some(m);
        }
        Ok(())
    }

    /// The measured state if it may be commanded against at node time `now_ns` (wall time
    /// `wall_ns`, monotonic, for the clock's own liveness).
    fn fresh(&mut self, now_ns: i64, wall_ns: i64) -> Result<Measured, Reject> {
        let timeout = self.cfg.guard.state_timeout_s;
        let advanced_at = match self.clock {
            Some((last, at)) if now_ns <= last => at,
            _ => wall_ns,
        };
        self.clock = Some((now_ns.max(self.clock.map_or(now_ns, |c| c.0)), advanced_at));
        let m = self.state.ok_or(Reject::NoState)?;
        let still = (wall_ns - advanced_at) as f64 / 1e9;
        if still > timeout {
            return Err(Reject::ClockStopped(still));
        }
        let age = (now_ns - m.stamp_ns) as f64 / 1e9;
        if age < 0.0 {
            return Err(Reject::FutureState(-age));
        }
        if age > timeout {
            return Err(Reject::Stale(age, timeout));
        }
        if m.session != fri::COMMANDING_ACTIVE || m.mode != fri::WRENCH || m.safety != fri::NORMAL_OPERATION {
            return Err(Reject::NotCommanding(m.session, m.mode, m.safety));
        }
        Ok(m)
    }

    /// The probe pose of the measured joints.
    pub fn measured_pose(&self) -> Option<Pose> {
        self.state.map(|m| self.chain.fk(&m.q))
    }

    /// The external force at the probe (N) the measured external torques imply.
    pub fn contact_force_estimate(&self) -> Option<f64> {
        let m = self.state?;
        let w = external_wrench(&self.chain, &m.q, &m.tau_ext)?;
        Some((w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt())
    }

    /// A target probe pose: guard, then IK seeded from the measured joints.
    pub fn on_target(&mut self, target: &Pose, now_ns: i64, wall_ns: i64) -> Result<Joints, Reject> {
        let m = self.fresh(now_ns, wall_ns)?;
        check_target(&self.cfg.guard, target, &self.chain.fk(&m.q))?;
        let sol = self.chain.ik(target, &m.q, &self.ik).map_err(|e| Reject::Ik(e.to_string()))?;
        check_joints(&self.chain, &sol)?;
        self.goal = Some(sol);
        self.unloaded = false;
        Ok(sol)
    }

    /// The contact force along the probe axis, as a flange-frame wrench (force, torque about
    /// the flange origin).
    pub fn contact_wrench(&self) -> [f64; 6] {
        let c = &self.chain.calibration;
        let f = sononav_kinematics::geom::scale(c.rotation.col(2), self.cfg.contact_force_n);
        let t = sononav_kinematics::geom::cross(c.translation, f);
        [f[0], f[1], f[2], t[0], t[1], t[2]]
    }

    /// `from` moved towards `to` within the wrench's rate limits over one period.
    fn ramp(&self, from: &[f64; 6], to: &[f64; 6]) -> [f64; 6] {
        let g = &self.cfg.guard;
        // A hair inside the limits, so rounding never trips the gate.
        let lim = [g.max_force_rate_n_s, g.max_torque_rate_nm_s].map(|r| r * self.dt() * (1.0 - 1e-6));
        let mut out = *from;
        for (k, lim) in lim.iter().enumerate() {
            let d: [f64; 3] = std::array::from_fn(|i| to[3 * k + i] - from[3 * k + i]);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let s = if n > *lim { lim / n } else { 1.0 };
            for i in 0..3 {
                out[3 * k + i] = from[3 * k + i] + s * d[i];
            }
        }
        out
    }

    /// Sends `cmd` if it passes its gate (`measured`: the fresh state's joints, or None for a
    /// hold of the last setpoint on a state that cannot be trusted).
    fn emit(&mut self, cmd: LBRWrenchCommand, measured: Option<&Joints>, hold: Option<Reject>) -> Tick {
        let gate = match measured {
            Some(q) => check_command(
                &self.chain,
                &self.cfg.guard,
                &cmd,
                q,
                &self.last_wrench,
                self.dt(),
                self.cfg.velocity_fraction,
            ),
            None => check_joints(&self.chain, &cmd.joint_position)
                .and_then(|()| check_wrench(&self.cfg.guard, &cmd.wrench, &self.last_wrench, self.dt())),
        };
        match (gate, hold) {
            (Ok(()), why) => {
                self.last_cmd = Some(cmd.joint_position);
                self.last_wrench = cmd.wrench;
                match why {
                    None => Tick::Command(cmd),
                    Some(why) => Tick::Hold(cmd, why),
                }
            }
            (Err(e), _) => Tick::Silent(e),
        }
    }

    fn hold(&mut self, joints: Joints, measured: Option<&Joints>, why: Reject) -> Tick {
        self.goal = None;
        let wrench = self.ramp(&self.last_wrench, &[0.0; 6]);
        let cmd = LBRWrenchCommand { joint_position: joints, wrench };
        match self.emit(cmd, measured, Some(why.clone())) {
            Tick::Silent(gate) => Tick::Silent(if matches!(why, Reject::NoState) { gate } else { why }),
            t => t,
        }
    }

    /// One control period at node time `now_ns` and monotonic wall time `wall_ns`.
    pub fn tick(&mut self, now_ns: i64, wall_ns: i64) -> Tick {
        let Some(latest) = self.state else { return Tick::Idle };
        let m = match self.fresh(now_ns, wall_ns) {
            Ok(m) => m,
            Err(why) => {
                self.was_fresh = false;
                // No new motion: keep the setpoint the robot already has.
                let q = self.last_cmd.unwrap_or(latest.q);
                return self.hold(q, None, why);
            }
        };
        let f = self.contact_force_estimate().unwrap_or(f64::INFINITY);
        let limit = self.cfg.guard.max_contact_force_n;
        if f > limit || self.unloaded {
            self.unloaded = true;
            self.was_fresh = true;
            return self.hold(m.q, Some(&m.q), Reject::ExternalForce(f, limit));
        }
        let margin = self.cfg.guard.tracking_margin_rad;
        let base = match self.last_cmd {
            Some(c) if self.was_fresh && (0..7).all(|i| (c[i] - m.q[i]).abs() <= margin) => c,
            // Stale → fresh, a restart elsewhere or a robot that did not follow: from where it is.
            _ => m.q,
        };
        self.was_fresh = true;
        let goal = self.goal.unwrap_or(base);
        let next = step_towards(&self.chain, &base, &goal, self.dt(), self.cfg.velocity_fraction);
        let wrench = self.ramp(&self.last_wrench, &self.contact_wrench());
        let cmd = LBRWrenchCommand { joint_position: next, wrench };
        match self.emit(cmd, Some(&m.q), None) {
            Tick::Silent(why) => self.hold(m.q, Some(&m.q), why),
            t => t,
        }
    }

    /// The joints last sent (what a hold keeps).
    pub fn last_command(&self) -> Option<Joints> {
        self.last_cmd
    }
}

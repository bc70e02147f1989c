//! The command core: measured joints and target probe poses in, one LBRWrenchCommand per tick
//! out. A target passes the guard, then IK seeded from the measured joints gives the goal;
//! each tick moves the commanded joints towards it at no more than a fraction of each joint's
//! velocity limit, with the contact force along the probe axis. Stale state → hold.

use crate::guard::{GuardConfig, Reject, check_command, check_joints, check_target};
use serde::{Deserialize, Serialize};
use sononav_kinematics::chain::step_towards;
use sononav_kinematics::{Chain, IkParams, Joints, Pose};
use sononav_msgs::lbr_fri_idl::LBRWrenchCommand;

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
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz > 0.0 && self.rate_hz <= 2000.0) {
            return Err(format!("rate_hz {} must be in (0, 2000]", self.rate_hz));
        }
        if !(self.velocity_fraction > 0.0 && self.velocity_fraction <= 1.0) {
            return Err(format!("velocity_fraction {} must be in (0, 1]", self.velocity_fraction));
        }
        if !(self.contact_force_n >= 0.0 && self.contact_force_n <= self.guard.max_force_n) {
            return Err(format!("contact_force_n {} must be in [0, max_force_n]", self.contact_force_n));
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
    /// Holding the last measured position (the command is that position, no wrench).
    Hold(LBRWrenchCommand, Reject),
}

pub struct Commander {
    pub chain: Chain,
    pub cfg: CommandConfig,
    ik: IkParams,
    measured: Option<(Joints, i64)>,
    last_cmd: Option<Joints>,
    goal: Option<Joints>,
}

impl Commander {
    pub fn new(chain: Chain, cfg: CommandConfig) -> Result<Commander, String> {
        cfg.validate()?;
        Ok(Commander { chain, cfg, ik: IkParams::default(), measured: None, last_cmd: None, goal: None })
    }

    pub fn dt(&self) -> f64 {
        1.0 / self.cfg.rate_hz
    }

    /// A new `/lbr/state` (measured joints) at `now_ns`.
    pub fn on_state(&mut self, q: Joints, now_ns: i64) -> Result<(), Reject> {
        check_joints(&self.chain, &q)?;
        if self.last_cmd.is_none() {
            self.last_cmd = Some(q);
        }
        self.measured = Some((q, now_ns));
        Ok(())
    }

    fn fresh(&self, now_ns: i64) -> Result<Joints, Reject> {
        let (q, t) = self.measured.ok_or(Reject::NoState)?;
        let age = (now_ns - t) as f64 / 1e9;
        if age > self.cfg.guard.state_timeout_s {
            return Err(Reject::Stale(age, self.cfg.guard.state_timeout_s));
        }
        Ok(q)
    }

    /// The probe pose of the measured joints.
    pub fn measured_pose(&self) -> Option<Pose> {
        self.measured.map(|(q, _)| self.chain.fk(&q))
    }

    /// A target probe pose: guard, then IK seeded from the measured joints.
    pub fn on_target(&mut self, target: &Pose, now_ns: i64) -> Result<Joints, Reject> {
        let q = self.fresh(now_ns)?;
        check_target(&self.cfg.guard, target, &self.chain.fk(&q))?;
        let sol = self.chain.ik(target, &q, &self.ik).map_err(|e| Reject::Ik(e.to_string()))?;
        check_joints(&self.chain, &sol)?;
        self.goal = Some(sol);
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

    /// Holding moves the setpoint onto the last measured position, velocity-limited, so even
    /// a hold never jumps.
    fn hold(&mut self, base: Joints, measured: Joints, why: Reject) -> Tick {
        let q = step_towards(&self.chain, &base, &measured, self.dt(), self.cfg.velocity_fraction);
        self.goal = None;
        self.last_cmd = Some(q);
        Tick::Hold(LBRWrenchCommand { joint_position: q, wrench: [0.0; 6] }, why)
    }

    pub fn tick(&mut self, now_ns: i64) -> Tick {
        let Some((measured, _)) = self.measured else { return Tick::Idle };
        let base = self.last_cmd.unwrap_or(measured);
        if let Err(why) = self.fresh(now_ns) {
            return self.hold(base, measured, why);
        }
        let goal = self.goal.unwrap_or(base);
        let next = step_towards(&self.chain, &base, &goal, self.dt(), self.cfg.velocity_fraction);
        let cmd = LBRWrenchCommand { joint_position: next, wrench: self.contact_wrench() };
        match check_command(&self.chain, &self.cfg.guard, &cmd, &base, self.dt(), self.cfg.velocity_fraction) {
            Ok(()) => {
                self.last_cmd = Some(next);
                Tick::Command(cmd)
            }
            Err(why) => self.hold(base, measured, why),
        }
    }

    /// The joints last sent (what a hold keeps).
    pub fn last_command(&self) -> Option<Joints> {
        self.last_cmd
    }
}

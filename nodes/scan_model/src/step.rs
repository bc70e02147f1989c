//! The hierarchical step (DESIGN.md §5): actions move by a step of `start_step_mm` /
//! `start_step_deg`; when the last `history` poses hold `close_pairs` pairs closer than `close`
//! (pose-vector distance, [`Convergence::vector`]) the step shrinks by 1 mm / 1° and the history
//! starts again; at step 0 (or after `max_steps`) the search ends. The RL environment and the
//! coordinator both count with [`HierarchicalStep`] from one [`StepConfig`], so the coordinator
//! reproduces the environment's episodes exactly.

use crate::geom::Pose;
use serde::{Deserialize, Serialize};

/// The step's constants: one struct for the environment and the coordinator (the paper's
/// values by default). Serialised flat into their configs, so files keep their keys.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StepConfig {
    /// RL steps per episode / goal (the paper's 120).
    pub max_steps: usize,
    pub start_step_mm: f64,
    pub start_step_deg: f64,
    /// Poses kept for the convergence rule.
    pub history: usize,
    /// Converged when at least this many pairs of kept poses are closer than `close`.
    pub close_pairs: usize,
    /// Pose-vector distance (position in mm, unit quaternion) below which two poses coincide.
    pub close: f64,
}

impl Default for StepConfig {
    fn default() -> Self {
        StepConfig { max_steps: 120, start_step_mm: 5.0, start_step_deg: 5.0, history: 30, close_pairs: 3, close: 0.01 }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepConfigError {
    #[error("max_steps must be ≥ 1")]
    NoSteps,
    #[error("start steps must be ≥ 1 mm and ≥ 1° (got {0} mm, {1}°)")]
    StartStep(f64, f64),
    #[error("convergence rule needs history ≥ 2, close_pairs ≥ 1 and close > 0 (got {0}, {1}, {2})")]
    Rule(usize, usize, f64),
}

impl StepConfig {
    pub fn validate(&self) -> Result<(), StepConfigError> {
        if self.max_steps == 0 {
            return Err(StepConfigError::NoSteps);
        }
        if !(self.start_step_mm >= 1.0 && self.start_step_deg >= 1.0) {
            return Err(StepConfigError::StartStep(self.start_step_mm, self.start_step_deg));
        }
        if self.history < 2 || self.close_pairs == 0 || self.close.is_nan() || self.close <= 0.0 {
            return Err(StepConfigError::Rule(self.history, self.close_pairs, self.close));
        }
        Ok(())
    }
}

/// What a pose reached did to the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepChange {
    /// Not converged: the step stays.
    Same,
    /// Converged: the step shrank by 1 mm / 1° and is still above 0.
    Shrunk,
    /// Converged down to 0: the search ends.
    Zero,
}

/// The step sizes and the convergence history of one search.
#[derive(Debug, Clone)]
pub struct HierarchicalStep {
    cfg: StepConfig,
    mm: f64,
    deg: f64,
    conv: Convergence,
}

impl HierarchicalStep {
    pub fn new(cfg: &StepConfig) -> Self {
        HierarchicalStep {
            cfg: *cfg,
            mm: cfg.start_step_mm,
            deg: cfg.start_step_deg,
            conv: Convergence::new(cfg.history, cfg.close_pairs, cfg.close),
        }
    }
    pub fn config(&self) -> &StepConfig {
        &self.cfg
    }
    /// A fresh search: full step, empty history.
    pub fn restart(&mut self) {
        self.mm = self.cfg.start_step_mm;
        self.deg = self.cfg.start_step_deg;
        self.conv.clear();
    }
    /// Step sizes (mm, degrees).
    pub fn sizes(&self) -> (f64, f64) {
        (self.mm, self.deg)
    }
    /// Step sizes in SI units (m, rad), as actions take them.
    pub fn si(&self) -> (f64, f64) {
        (self.mm / 1000.0, self.deg.to_radians())
    }
    /// Adds a pose to the history without the rule (a search's start pose).
    pub fn note(&mut self, pose: &Pose) {
        self.conv.push(pose);
    }
    /// The pose an action reached: enters the history; on convergence the step shrinks.
    pub fn reached(&mut self, pose: &Pose) -> StepChange {
        if !self.conv.push(pose) {
            return StepChange::Same;
        }
        self.mm = (self.mm - 1.0).max(0.0);
        self.deg = (self.deg - 1.0).max(0.0);
        self.conv.clear();
        self.conv.push(pose);
        if self.mm <= 0.0 || self.deg <= 0.0 { StepChange::Zero } else { StepChange::Shrunk }
    }
    /// The kept pose vectors, oldest first (for checkpoints).
    pub fn history(&self) -> Vec<[f64; 7]> {
        self.conv.history()
    }
    /// Restores sizes and history written by [`HierarchicalStep::sizes`] / [`HierarchicalStep::history`].
    pub fn restore(&mut self, mm: f64, deg: f64, history: &[[f64; 7]]) {
        (self.mm, self.deg) = (mm, deg);
        self.conv.restore(history);
    }
}

/// The hierarchical step's convergence rule (DESIGN.md §5): the last `keep` poses are kept;
/// when at least `pairs` pairs of them are closer than `close` (pose vector distance, see
/// [`Convergence::vector`]) the pose has converged.
#[derive(Debug, Clone)]
pub struct Convergence {
    poses: std::collections::VecDeque<[f64; 7]>,
    keep: usize,
    pairs: usize,
    close: f64,
}

impl Convergence {
    pub fn new(keep: usize, pairs: usize, close: f64) -> Self {
        Convergence { poses: std::collections::VecDeque::new(), keep, pairs, close }
    }
    pub fn clear(&mut self) {
        self.poses.clear();
    }
    /// The kept pose vectors, oldest first (for checkpoints).
    pub fn history(&self) -> Vec<[f64; 7]> {
        self.poses.iter().copied().collect()
    }
    /// Replaces the kept poses (the newest `keep` of `h`).
    pub fn restore(&mut self, h: &[[f64; 7]]) {
        self.poses = h[h.len().saturating_sub(self.keep)..].iter().copied().collect();
    }
    /// Pose vector: position in mm and the unit quaternion with w ≥ 0.
    pub fn vector(p: &Pose) -> [f64; 7] {
        let q = p.quat();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        let t = p.translation;
        [t[0] * 1000.0, t[1] * 1000.0, t[2] * 1000.0, s * q.w, s * q.x, s * q.y, s * q.z]
    }
    /// Adds a pose; true when at least `pairs` pairs of kept poses are closer than `close`.
    pub fn push(&mut self, p: &Pose) -> bool {
        if self.poses.len() == self.keep {
            self.poses.pop_front();
        }
        self.poses.push_back(Self::vector(p));
        let mut n = 0;
        let v: Vec<&[f64; 7]> = self.poses.iter().collect();
        for i in 0..v.len() {
            for j in i + 1..v.len() {
                let d2: f64 = (0..7).map(|k| (v[i][k] - v[j][k]).powi(2)).sum();
                if d2.sqrt() < self.close {
                    n += 1;
                }
            }
        }
        n >= self.pairs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Mat3;

    fn at(x_mm: f64) -> Pose {
        Pose::new(Mat3::IDENTITY, [x_mm / 1000.0, 0.0, 0.0])
    }

    #[test]
    fn three_close_pairs_shrink_the_step_by_one_and_five_shrinks_reach_zero() {
        let mut s = HierarchicalStep::new(&StepConfig::default());
        s.note(&at(0.0));
        // Three poses at one place make three close pairs: the rule fires on the third.
        assert_eq!(s.reached(&at(0.0)), StepChange::Same);
        assert_eq!(s.reached(&at(0.0)), StepChange::Shrunk);
        assert_eq!(s.sizes(), (4.0, 4.0));
        assert_eq!(s.history().len(), 1, "history restarts at the converged pose");
        for want in [3.0, 2.0, 1.0] {
            s.reached(&at(0.0));
            assert_eq!(s.reached(&at(0.0)), StepChange::Shrunk);
            assert_eq!(s.sizes().0, want);
        }
        s.reached(&at(0.0));
        assert_eq!(s.reached(&at(0.0)), StepChange::Zero);
        // Far-apart poses never converge.
        s.restart();
        assert_eq!(s.sizes(), (5.0, 5.0));
        assert!((0..40).all(|i| s.reached(&at(i as f64)) == StepChange::Same));
        assert_eq!(s.history().len(), 30, "keeps the last 30");
    }

    #[test]
    fn bad_configs_are_named() {
        let bad = |c: StepConfig| c.validate().unwrap_err().to_string();
        assert!(bad(StepConfig { max_steps: 0, ..Default::default() }).contains("max_steps"));
        assert!(bad(StepConfig { start_step_mm: 0.5, ..Default::default() }).contains("start steps"));
        assert!(bad(StepConfig { close: f64::NAN, ..Default::default() }).contains("close"));
        assert!(StepConfig::default().validate().is_ok());
    }
}

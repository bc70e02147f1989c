//! Probe kinematics (paper III-B): probe-centric actions `world_from_probe ← world_from_probe ·
//! T_action`, the 1-DOF z following the skin, and a tilt limit (an action that would tilt the
//! probe beyond it is not applied). Poses in metres, angles in radians.

use crate::geom::{Mat3, Pose};
use crate::skin::SkinMap;
use serde::{Deserialize, Serialize};

/// The 10 action primitives, in the order of the policy's Q-values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Translate along probe +x (elevational).
    TransXPos,
    TransXNeg,
    /// Translate along probe +y (along the array).
    TransYPos,
    TransYNeg,
    /// Rotate about probe +x (tilts the image plane).
    RotXPos,
    RotXNeg,
    /// Rotate about probe +y (rocks the probe in plane).
    RotYPos,
    RotYNeg,
    /// Rotate about the probe axis.
    RotZPos,
    RotZNeg,
}

impl Action {
    pub const ALL: [Action; 10] = [
        Action::TransXPos,
        Action::TransXNeg,
        Action::TransYPos,
        Action::TransYNeg,
        Action::RotXPos,
        Action::RotXNeg,
        Action::RotYPos,
        Action::RotYNeg,
        Action::RotZPos,
        Action::RotZNeg,
    ];

    pub fn index(self) -> usize {
        Action::ALL.iter().position(|&a| a == self).expect("in ALL")
    }

    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }

    /// The probe-frame transform of this action for a step of `trans_m` / `rot_rad`.
    pub fn transform(self, trans_m: f64, rot_rad: f64) -> Pose {
        let t = |v: [f64; 3]| Pose::new(Mat3::IDENTITY, v);
        let r = |axis: [f64; 3], a: f64| Pose::new(Mat3::from_axis_angle(axis, a), [0.0; 3]);
        match self {
            Action::TransXPos => t([trans_m, 0.0, 0.0]),
            Action::TransXNeg => t([-trans_m, 0.0, 0.0]),
            Action::TransYPos => t([0.0, trans_m, 0.0]),
            Action::TransYNeg => t([0.0, -trans_m, 0.0]),
            Action::RotXPos => r([1.0, 0.0, 0.0], rot_rad),
            Action::RotXNeg => r([1.0, 0.0, 0.0], -rot_rad),
            Action::RotYPos => r([0.0, 1.0, 0.0], rot_rad),
            Action::RotYNeg => r([0.0, 1.0, 0.0], -rot_rad),
            Action::RotZPos => r([0.0, 0.0, 1.0], rot_rad),
            Action::RotZNeg => r([0.0, 0.0, 1.0], -rot_rad),
        }
    }
}

/// What an action did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Moved,
    /// Not applied: the result would tilt beyond the limit.
    TiltLimited,
}

/// The probe on a patient: skin following and the tilt limit.
#[derive(Debug, Clone)]
pub struct ProbeKinematics {
    pub skin: SkinMap,
    pub max_tilt_rad: f64,
}

impl ProbeKinematics {
    pub const DEFAULT_MAX_TILT_DEG: f64 = 30.0;

    pub fn new(skin: SkinMap) -> ProbeKinematics {
        ProbeKinematics { skin, max_tilt_rad: Self::DEFAULT_MAX_TILT_DEG.to_radians() }
    }

    /// Puts the probe face on the skin: (x, y) clamped to the patient, z = f(x, y).
    pub fn on_skin(&self, pose: &Pose) -> Pose {
        let (x, y) = self.skin.clamp(pose.translation[0], pose.translation[1]);
        Pose { rotation: pose.rotation.orthonormalized(), translation: [x, y, self.skin.height(x, y)] }
    }

    /// Applies `action`; returns the new pose (on the skin) and whether it moved.
    pub fn apply(&self, pose: &Pose, action: Action, trans_m: f64, rot_rad: f64) -> (Pose, Outcome) {
        let next = self.on_skin(&pose.compose(&action.transform(trans_m, rot_rad)));
        if next.tilt() > self.max_tilt_rad + 1e-12 {
            return (*pose, Outcome::TiltLimited);
        }
        (next, Outcome::Moved)
    }

    /// A probe pointing straight down at (x, y) on the skin, its array (+y) at `yaw_rad` from world +y.
    pub fn upright(&self, x: f64, y: f64, yaw_rad: f64) -> Pose {
        let (s, c) = yaw_rad.sin_cos();
        let py = [-s, c, 0.0];
        let pz = [0.0, 0.0, -1.0];
        let r = Mat3::from_columns(crate::geom::cross(py, pz), py, pz);
        self.on_skin(&Pose::new(r, [x, y, 0.0]))
    }

    /// A random start on a patient spanning `bounds` (x, y in m): x ~ U(0.3, 0.7)·W,
    /// y ~ U(0.2, 0.8)·L, upright on the skin, rotated about the probe axis uniformly in
    /// [0, 360°). The RL environment's starts and the coordinator's repositioning.
    pub fn random_upright(&self, bounds: ([f64; 2], [f64; 2]), rng: &mut crate::noise::Rng) -> Pose {
        let (bx, by) = bounds;
        let x = bx[0] + rng.range(0.3, 0.7) * (bx[1] - bx[0]);
        let y = by[0] + rng.range(0.2, 0.8) * (by[1] - by[0]);
        self.upright(x, y, rng.range(0.0, std::f64::consts::TAU))
    }

    /// A [`ProbeKinematics::random_upright`] start at least `min_m` and `min_rad` from `goal`
    /// (an honest start: not next to the view). None when 10 000 draws found none.
    pub fn random_upright_away(
        &self,
        bounds: ([f64; 2], [f64; 2]),
        goal: &Pose,
        min_m: f64,
        min_rad: f64,
        rng: &mut crate::noise::Rng,
    ) -> Option<Pose> {
        (0..10_000).map(|_| self.random_upright(bounds, rng)).find(|p| {
            let (d, t) = p.distance(goal);
            d >= min_m && t >= min_rad
        })
    }
}

/// The hierarchical step's convergence rule (DESIGN.md §5): the last `keep` poses are kept;
/// when at least `pairs` pairs of them are closer than `close` (pose vector distance, see
/// [`Convergence::vector`]) the pose has converged. Shared by the RL environment and the
/// coordinator.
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
    use crate::phantom::{Phantom, PhantomSize, PhantomSpec, StdView};

    #[test]
    fn starts_away_from_a_goal_are_far_enough_and_on_the_skin() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let kin = super::ProbeKinematics::new(ph.skin.clone());
        let mut rng = crate::noise::Rng::new(4);
        for v in StdView::ALL {
            let goal = ph.view(v);
            for _ in 0..50 {
                let p = kin.random_upright_away(ph.skin.bounds(), &goal, 0.03, 30f64.to_radians(), &mut rng).unwrap();
                let (d, t) = p.distance(&goal);
                assert!(d >= 0.03 && t.to_degrees() >= 30.0, "{d} m, {}°", t.to_degrees());
                let [x, y, z] = p.translation;
                assert!((z - kin.upright(x, y, 0.0).translation[2]).abs() < 1e-9, "on the skin");
            }
        }
        // Farther than the patient allows: none, not a loop for ever.
        assert!(kin.random_upright_away(ph.skin.bounds(), &ph.view(StdView::Psl), 10.0, 0.0, &mut rng).is_none());
    }

    #[test]
    fn the_anatomy_frame_turns_with_the_session_and_back() {
        let ph =
            Phantom::generate(&PhantomSpec { size: PhantomSize::Small, session: 1, ..Default::default() }).unwrap();
        let yaw = ph.session.yaw_deg.to_radians();
        assert!(yaw.abs() > 1e-3);
        // The spine's direction on the table is world +y turned by the session's yaw.
        let (dx, dy) = (-yaw.sin() * 10.0, yaw.cos() * 10.0);
        let (lat, along) = ph.to_anatomy(dx, dy);
        assert!(lat.abs() < 1e-12 && (along - 10.0).abs() < 1e-12, "{lat} {along}");
        let (bx, by) = ph.from_anatomy(3.0, -7.0);
        let (l, a) = ph.to_anatomy(bx, by);
        assert!((l - 3.0).abs() < 1e-12 && (a + 7.0).abs() < 1e-12);
    }
}

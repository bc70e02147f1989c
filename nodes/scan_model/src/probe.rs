//! The probe on a patient: the 1-DOF z following the skin, the tilt limit (an action that
//! would tilt the probe beyond it is not applied) and random upright starts. Metres, radians.

use crate::action::{Action, Outcome};
use crate::geom::{Mat3, Pose};
use crate::rng::Rng;
use crate::skin::SkinMap;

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
    pub fn random_upright(&self, bounds: ([f64; 2], [f64; 2]), rng: &mut Rng) -> Pose {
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
        rng: &mut Rng,
    ) -> Option<Pose> {
        (0..10_000).map(|_| self.random_upright(bounds, rng)).find(|p| {
            let (d, t) = p.distance(goal);
            d >= min_m && t >= min_rad
        })
    }
}

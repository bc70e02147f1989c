//! The patient as the coordinator sees it: the probe kinematics on the patient's skin (skin
//! following, tilt limit) and random upright repositioning targets, optionally bounded so one
//! command stays below the robot guard's step limit.

use crate::Patient;
use scan_model::{Action, Outcome, Pose, ProbeKinematics, Rng};

pub struct SkinPatient {
    pub kin: ProbeKinematics,
    /// x, y ranges of the patient (m).
    pub bounds: ([f64; 2], [f64; 2]),
    /// The largest repositioning move (m, rad), e.g. `Config::max_move()`; None = unbounded
    /// (the in-process evaluation, which has no guard).
    pub max_move: Option<(f64, f64)>,
}

impl SkinPatient {
    pub fn new(kin: ProbeKinematics, max_move: Option<(f64, f64)>) -> SkinPatient {
        let bounds = kin.skin.bounds();
        SkinPatient { kin, bounds, max_move }
    }
}

impl Patient for SkinPatient {
    fn apply(&self, pose: &Pose, action: Action, trans_m: f64, rot_rad: f64) -> (Pose, Outcome) {
        self.kin.apply(pose, action, trans_m, rot_rad)
    }

    /// A random upright pose on the patient; with a bound, reached in moves within it (the
    /// robot's guard would refuse a longer one), else in one.
    fn random_pose(&self, from: &Pose, rng: &mut Rng) -> Vec<Pose> {
        let target = self.kin.random_upright(self.bounds, rng);
        match self.max_move {
            Some((max_m, max_rad)) => crate::sweep::route(&self.kin, from, &target, max_m, max_rad),
            None => vec![target],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_images::curved_back;

    /// Repositioning goes anywhere on the patient, in moves within the coordinator's bound (the
    /// default 50 mm / 30°, below the guard's 80 mm / 45°), to a pose upright on the skin.
    #[test]
    fn repositioning_goes_anywhere_in_moves_the_guard_accepts() {
        let max_move = crate::Config::default().max_move();
        let patient = SkinPatient::new(curved_back(), Some(max_move));
        let free = SkinPatient::new(curved_back(), None);
        let mut rng = Rng::new(3);
        let (mut far, mut hops) = (0, 0);
        for _ in 0..300 {
            let mut from = patient.kin.random_upright(patient.bounds, &mut rng);
            for _ in 0..5 {
                let a = Action::ALL[(rng.next_u64() % 10) as usize];
                from = patient.kin.apply(&from, a, 0.002, 5f64.to_radians()).0;
            }
            let mut same = rng.clone();
            let moves = patient.random_pose(&from, &mut rng);
            // The same draw as the environment's, whatever the bound.
            let goal = *moves.last().unwrap();
            assert_eq!(free.random_pose(&from, &mut same), vec![goal]);
            let mut at = from;
            for p in &moves {
                let (d, th) = at.distance(p);
                assert!(d <= max_move.0 + 1e-9 && th <= max_move.1 + 1e-9, "{d} m / {}°", th.to_degrees());
                at = *p;
            }
            let [x, y, z] = goal.translation;
            assert!((z - patient.kin.upright(x, y, 0.0).translation[2]).abs() < 1e-9, "on the skin");
            assert!((goal.rotation.col(2)[2] + 1.0).abs() < 1e-9, "upright");
            far += usize::from(from.distance(&goal).0 > max_move.0);
            hops += moves.len();
        }
        assert!(far > 30 && hops > 400, "far draws are reached in several moves ({far} far, {hops} moves)");
    }
}

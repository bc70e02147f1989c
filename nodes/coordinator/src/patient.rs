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

    /// A random upright pose on the patient; with a bound, pulled towards `from` until it is
    /// within it (a refusal by the guard would abort the goal).
    fn random_pose(&self, from: &Pose, rng: &mut Rng) -> Pose {
        let target = self.kin.random_upright(self.bounds, rng);
        let Some((max_m, max_rad)) = self.max_move else {
            return target;
        };
        // Yaw of an upright pose: its lateral axis is (−sin ψ, cos ψ, 0).
        let yaw = |p: &Pose| {
            let a = p.rotation.col(1);
            (-a[0]).atan2(a[1])
        };
        let (y0, y1) = (yaw(from), yaw(&target));
        let dyaw = (y1 - y0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let (p0, p1) = (from.translation, target.translation);
        let mut s = 1.0;
        loop {
            let p = self.kin.upright(p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1]), y0 + s * dyaw);
            let (d, th) = from.distance(&p);
            // Small enough s gives `from` itself, uprighted: within its ≤ 30° tilt.
            if (d <= max_m && th <= max_rad) || s < 1e-3 {
                return p;
            }
            s *= 0.5;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scan_model::SkinMap;

    /// A curved back, 20 × 30 cm: z = 0.1 + 0.02·cos(x / 6 cm) (metres).
    fn back() -> ProbeKinematics {
        let (nx, ny, dx) = (101, 151, 0.002);
        let heights = (0..ny).flat_map(|_| (0..nx).map(move |i| 0.1 + 0.02 * ((i as f64 * dx - 0.1) / 0.06).cos()));
        ProbeKinematics::new(SkinMap { x0: 0.0, y0: 0.0, dx, dy: dx, nx, ny, heights: heights.collect() })
    }

    /// Repositioning targets stay within the coordinator's move bound (the default 50 mm /
    /// 30°, below the guard's 80 mm / 45°), upright on the skin.
    #[test]
    fn repositioning_targets_are_one_command_away() {
        let max_move = crate::Config::default().max_move();
        let patient = SkinPatient::new(back(), Some(max_move));
        let mut rng = Rng::new(3);
        let mut moved = 0;
        for _ in 0..300 {
            let mut from = patient.kin.random_upright(patient.bounds, &mut rng);
            for _ in 0..5 {
                let a = Action::ALL[(rng.next_u64() % 10) as usize];
                from = patient.kin.apply(&from, a, 0.002, 5f64.to_radians()).0;
            }
            let p = patient.random_pose(&from, &mut rng);
            let (d, th) = from.distance(&p);
            assert!(d <= max_move.0 + 1e-9 && th <= max_move.1 + 1e-9, "{d} m / {}°", th.to_degrees());
            let [x, y, z] = p.translation;
            assert!((z - patient.kin.upright(x, y, 0.0).translation[2]).abs() < 1e-9, "on the skin");
            assert!((p.rotation.col(2)[2] + 1.0).abs() < 1e-9, "upright");
            moved += usize::from(d > 0.005 || th.to_degrees() > 5.0);
        }
        assert!(moved > 200, "repositioning still moves the probe ({moved} of 300)");
        // Unbounded: the plain random upright draw of the environment.
        let free = SkinPatient::new(back(), None);
        let (mut a, mut b) = (Rng::new(9), Rng::new(9));
        let from = free.kin.upright(0.1, 0.15, 0.0);
        assert_eq!(free.random_pose(&from, &mut a), free.kin.random_upright(free.bounds, &mut b));
    }
}

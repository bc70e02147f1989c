//! Probe kinematics (paper III-B), from `scan_model`: actions, skin following, the tilt limit and
//! the step's convergence rule. The tests here try them on phantoms.

pub use scan_model::probe::ProbeKinematics;
pub use scan_model::step::Convergence;
pub use scan_model::{Action, Outcome};

#[cfg(test)]
mod tests {
    use crate::phantom::{Phantom, PhantomSize, PhantomSpec, StdView};

    #[test]
    fn starts_away_from_a_goal_are_far_enough_and_on_the_skin() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let kin = super::ProbeKinematics::new(ph.skin.clone());
        let mut rng = scan_model::Rng::new(4);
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

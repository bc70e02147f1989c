//! The dual-agent method in process: the coordinator core (the same state machine as the
//! `coordinator` node) over the navigation environment, the policy deciding and the view
//! recognizer marking candidates on each decision image. Serves `sononav evaluate
//! --method rl+dl|rl+asr+dl` (with `+lc` / `+ml`, the checks after the search: [`Checks`])
//! and the in-process repeat runs of the demo patient. Poses in metres (`world_from_probe`).

use crate::env::{EnvConfig, NavEnv};
use crate::evaluate::{Case, protocol};
use coordinator::inproc::{Episode, SimProbe, run};
use coordinator::patient::SkinPatient;
use coordinator::{Config, Machine};
use scan_model::{Pose, StdView};
use sim_probe::Phantom;

/// The environment's patient as the coordinator sees it: its kinematics, unbounded moves (no
/// robot guard in process).
pub fn env_patient(env: &NavEnv) -> SkinPatient {
    SkinPatient { kin: env.kin.clone(), bounds: env.bounds(), max_move: None }
}

/// The environment as a simulated probe; `obs` is the policy's frame stack.
pub struct EnvProbe<'a> {
    pub env: &'a mut NavEnv,
    pub obs: Vec<u8>,
}

impl SimProbe for EnvProbe<'_> {
    fn move_to(&mut self, pose: &Pose) {
        self.obs = self.env.teleport(pose);
    }
    fn pose(&self) -> Pose {
        self.env.pose()
    }
    fn coupled(&self) -> bool {
        scan_model::nonzero_fraction(self.env.image()) >= self.env.cfg.min_nonzero
    }
}

/// One acquisition from `start`.
pub fn episode(
    env: &mut NavEnv,
    start: Pose,
    cfg: Config,
    view: StdView,
    policy: &mut dyn FnMut(&[u8]) -> usize,
    recognizer: &mut dyn FnMut(&[u8]) -> [f64; 4],
) -> Result<Episode, crate::Error> {
    let patient = env_patient(env);
    let mut m = Machine::new(cfg, patient).map_err(crate::Error::from)?;
    let obs = env.reset_at(start);
    let mut probe = EnvProbe { env, obs };
    // The decision is what the next observation's previous-action byte names (for a policy
    // that reads it): the robot then moves by pose, which carries no action.
    let decide = |p: &mut EnvProbe| {
        let a = policy(&p.obs);
        p.env.set_prev_action(scan_model::Action::from_index(a));
        a
    };
    Ok(run(&mut m, &mut probe, view, cfg.step.max_steps as u32, decide, |p| recognizer(p.env.image()))?)
}

/// The two agents: observation → action, and image → P(PSL, PSAP, TSP, background).
pub struct Agents<'a> {
    pub policy: &'a mut dyn FnMut(&[u8]) -> usize,
    pub recognizer: &'a mut dyn FnMut(&[u8]) -> [f64; 4],
}

/// The Table III protocol through the coordinator: the same starts and scoring as
/// [`crate::evaluate::evaluate_view`].
pub fn evaluate_view(
    phantoms: &[Phantom],
    view: StdView,
    env_cfg: EnvConfig,
    cfg: Config,
    starts: impl Into<crate::evaluate::Starts>,
    seed: u64,
    agents: &mut Agents,
) -> Result<Vec<Case>, crate::Error> {
    let cfg = Config { step: env_cfg.step, ..cfg };
    protocol(phantoms, view, env_cfg, starts, seed, |env, start, _| {
        let ep = episode(env, start, cfg, view, agents.policy, agents.recognizer)?;
        env.teleport(&ep.finish.final_pose);
        Ok((ep.finish.steps as usize, vec![]))
    })
}

/// The patients' cranial direction in the world frame: the simulated patients lie along +y.
pub const CRANIAL: [f64; 2] = [0.0, 1.0];

/// What the coordinator checks after a search, beyond the paper: the midline sweep (`+ml`),
/// the level count from the sacrum (`+lc`) and the placement at the end (`+fp`); the chain
/// is [`coordinator::checks`], the same one the node runs.
pub use coordinator::checks::Checks;

/// The dual-agent method with checks after the search: a lateral sweep finds the midline
/// and, where the probe is off its view's line, moves it there ([`midline_move`]); then
/// sagittal sweeps around that pose count the levels and, where a majority says it is at
/// another level than the goal's, move it by that many pitches
/// ([`coordinator::checks::level_move`]). A probe
/// moved by either searches once more from there (the steps of both searches count), and the
/// checks after that search move the probe without a third. Same starts and scoring as
/// [`evaluate_view`].
#[allow(clippy::too_many_arguments)]
pub fn evaluate_view_checked(
    phantoms: &[Phantom],
    view: StdView,
    env_cfg: EnvConfig,
    cfg: Config,
    checks: &Checks,
    starts: impl Into<crate::evaluate::Starts>,
    seed: u64,
    agents: &mut Agents,
) -> Result<Vec<Case>, crate::Error> {
    let cfg = Config { step: env_cfg.step, ..cfg };
    let (mut by_midline, mut by_levels, mut searches) = ([0; 2], [0; 2], 0);
    let cases = protocol(phantoms, view, env_cfg, starts, seed, |env, start, _| {
        let (mut from, mut steps) = (start, 0);
        searches += 1;
        // At most two searches: the checks after the second move the probe without a third.
        let mut k = 0;
        let end = loop {
            let ep = episode(env, from, cfg, view, agents.policy, agents.recognizer)?;
            steps += ep.finish.steps as usize;
            let c = check_search(env, view, &ep.finish.final_pose, checks);
            by_midline[k] += usize::from(c.by_midline);
            by_levels[k] += usize::from(c.by_levels);
            let (at, moved) = (c.pose, c.moved());
            if !moved || k == 1 {
                break at;
            }
            (from, k) = (at, 1);
        };
        let end = match &checks.place {
            Some(plan) => place(env, view, &end, plan),
            None => end,
        };
        env.teleport(&end);
        Ok((steps, vec![]))
    })?;
    if checks.midline.is_some() {
        eprintln!(
            "midline, {}: moved {} of {searches} searches onto the view's line, and {} second searches",
            view.name(),
            by_midline[0],
            by_midline[1]
        );
    }
    if checks.levels.is_some() {
        eprintln!(
            "level count, {}: moved {} of {searches} searches to another level, and {} second searches",
            view.name(),
            by_levels[0],
            by_levels[1]
        );
    }
    Ok(cases)
}

const IMAGING: coordinator::checks::Imaging =
    (scan_model::image::SIZE, scan_model::image::SIZE, scan_model::image::PIXEL_M);

/// The checks after a search that ended at `end` ([`coordinator::checks::check_search`]).
pub fn check_search(env: &NavEnv, view: StdView, end: &Pose, checks: &Checks) -> coordinator::checks::Checked {
    coordinator::checks::check_search(view, end, &env.kin, CRANIAL, checks, IMAGING, |x, y, yaw| {
        env.image_at(x, y, yaw)
    })
}

/// Where the midline sweep would move a search that ended at `end`, or None where it stays
/// (on its view's line within tolerance, or the sweep found no midline).
pub fn midline_move(env: &NavEnv, view: StdView, end: &Pose, plan: &coordinator::midline::MidlinePlan) -> Option<Pose> {
    coordinator::checks::midline_move(view, end, &env.kin, CRANIAL, plan, IMAGING, |x, y, yaw| env.image_at(x, y, yaw))
}

/// The fine placement after the search (`+fp`, [`coordinator::place`]): the probe stood
/// upright on the skin where the sweeps say the view is; where no sweep found anything, the
/// search's end.
pub fn place(env: &NavEnv, view: StdView, end: &Pose, plan: &coordinator::place::PlacePlan) -> Pose {
    coordinator::checks::placed(view, end, &env.kin, CRANIAL, plan, IMAGING, |x, y, yaw| env.image_at(x, y, yaw))
}

#[cfg(test)]
mod tests {
    use super::*;
    use scan_model::{Action, Rng};
    use sim_probe::{PhantomSize, PhantomSpec};

    /// The midline check on a v2 patient: a probe at its view's goal stays; moved across the
    /// spine (to the other side, or off it), it is put back on the goal's line (the
    /// anatomy's own, not the sweep's) within the check's tolerance, within 2 mm of the same height
    /// along the spine (the sweep runs square to the probe's array, the spine's local axis).
    #[test]
    fn the_midline_check_puts_a_probe_back_on_its_views_line() {
        use sim_probe::PhantomModel;
        let spec = PhantomSpec { size: PhantomSize::Small, model: PhantomModel::V2, subject: 3, ..Default::default() };
        let ph = Phantom::generate(&spec).unwrap();
        let plan = coordinator::midline::MidlinePlan::default();
        for view in [StdView::Psl, StdView::Psap] {
            let env = NavEnv::new(&ph, view, EnvConfig { asr: false, obs_size: 30, ..Default::default() }).unwrap();
            let goal = ph.view(view);
            assert_eq!(midline_move(&env, view, &goal, &plan), None, "{view:?} at its goal");
            for lateral in [-40.0, -25.0, 20.0, 35.0] {
                let (dx, dy) = ph.from_anatomy(lateral, 0.0);
                let mut p = goal;
                p.translation[0] += dx / 1000.0;
                p.translation[1] += dy / 1000.0;
                let p = env.kin.on_skin(&p);
                let back =
                    midline_move(&env, view, &p, &plan).unwrap_or_else(|| panic!("{view:?} {lateral} mm: stays"));
                let (lat, along) = ph.to_anatomy(
                    (back.translation[0] - goal.translation[0]) * 1000.0,
                    (back.translation[1] - goal.translation[1]) * 1000.0,
                );
                assert!(
                    lat.abs() <= plan.tolerance_mm && along.abs() < 2.0,
                    "{view:?} {lateral} mm → {lat:.1}, {along:.1}"
                );
            }
        }
    }

    /// The fine placement on a v2 patient, judged on the anatomy's goal (not the sweeps'):
    /// a probe near its view's goal, 5–8 mm across and up to 10 mm along the spine, tilted
    /// and rocked 10°, ends upright and on the view's line; along the spine PSL ends nearer
    /// the goal than it started, and PSAP, which the plan does not place along, stays where
    /// the search left it. (TSP's sweeps, beside the midline, miscount on this small patient;
    /// its along placement was chosen on the full-size select patients, where it helps.)
    #[test]
    fn the_fine_placement_ends_upright_on_the_line_and_near_the_goal() {
        use scan_model::Action;
        use sim_probe::PhantomModel;
        let spec = PhantomSpec { size: PhantomSize::Small, model: PhantomModel::V2, subject: 3, ..Default::default() };
        let ph = Phantom::generate(&spec).unwrap();
        // The along placement is judged without the turn to the spine: on this small patient
        // the turned probe's level sweeps miscount one of PSL's five starts (7.6 mm along).
        // With the turn (the default) every end is still upright, on the line, and turned
        // within 5° of the goal's yaw.
        for plan in [coordinator::place::PlacePlan { square: [0.0; 3], ..Default::default() }, Default::default()] {
            let turned = plan.square[0] > 0.0;
            let starts = [
                (6.0, 0.0, Action::RotXPos),
                (-7.0, 8.0, Action::RotYNeg),
                (5.0, -9.0, Action::RotXNeg),
                (-8.0, -4.0, Action::RotYPos),
                (6.0, 10.0, Action::RotXNeg),
            ];
            for (vi, view) in StdView::ALL.into_iter().enumerate() {
                let env = NavEnv::new(&ph, view, EnvConfig { asr: false, obs_size: 30, ..Default::default() }).unwrap();
                let goal = ph.view(view);
                let (mut before, mut after) = (0.0, 0.0);
                for (lateral, along, tilt) in starts {
                    let (dx, dy) = ph.from_anatomy(lateral, along);
                    let mut p = goal.compose(&tilt.transform(0.0, 10f64.to_radians()));
                    p.translation[0] += dx / 1000.0;
                    p.translation[1] += dy / 1000.0;
                    let p = env.kin.on_skin(&p);
                    let at = place(&env, view, &p, &plan);
                    assert!(at.tilt() < 1e-9, "{view:?}: tilt {:.2}°", at.tilt().to_degrees());
                    let (lat, al) = ph.to_anatomy(
                        (at.translation[0] - goal.translation[0]) * 1000.0,
                        (at.translation[1] - goal.translation[1]) * 1000.0,
                    );
                    let yaw = at.distance(&goal).1.to_degrees();
                    eprintln!("{view:?} from ({lateral}, {along}) mm: ends ({lat:.1}, {al:.1}), {yaw:.1}° off");
                    assert!(yaw <= 5.0, "{view:?} from ({lateral}, {along}) mm: {yaw:.1}° off the goal");
                    assert!(lat.abs() <= 3.5, "{view:?} from ({lateral}, {along}) mm: {lat:.1} mm off the line");
                    if !plan.along[vi] {
                        assert!(
                            (al - along).abs() <= 1.0,
                            "{view:?} from ({lateral}, {along}) mm: moved along to {al:.1}"
                        );
                    }
                    (before, after) = (before + along.abs(), after + al.abs());
                }
                if plan.along[vi] && view == StdView::Psl && !turned {
                    assert!(
                        after < 0.5 * before,
                        "{view:?}: mean along error {:.1} mm from {:.1}",
                        after / 5.0,
                        before / 5.0
                    );
                }
            }
        }
    }

    /// Whatever the search does, the midline check leaves the probe on its view's line: a
    /// policy that walks at random (and a recognizer that sees background only, so the
    /// coordinator repositions the probe at random too) ends anywhere across the back; with
    /// `+ml` every end is within the check's tolerance of the goal's line (the anatomy's).
    #[test]
    fn the_checked_method_ends_on_the_views_line_whatever_the_search() {
        use sim_probe::PhantomModel;
        let spec = PhantomSpec { size: PhantomSize::Small, model: PhantomModel::V2, subject: 3, ..Default::default() };
        let phs = [Phantom::generate(&spec).unwrap()];
        let env_cfg = EnvConfig { asr: false, obs_size: 30, ..Default::default() };
        let cfg = Config { use_recognizer: true, ..Default::default() };
        let run = |checks: &Checks| {
            // Actions drawn from the image's bytes and a counter: a walk that goes anywhere.
            let mut n = 0u64;
            let mut policy = |obs: &[u8]| {
                n += 1;
                (obs.iter().step_by(5).fold(n, |h, &b| h.wrapping_mul(31).wrapping_add(b as u64)) % 10) as usize
            };
            let mut background = |_: &[u8]| [0.0, 0.0, 0.0, 1.0];
            let mut agents = Agents { policy: &mut policy, recognizer: &mut background };
            evaluate_view_checked(&phs, StdView::Psap, env_cfg, cfg, checks, 8, 11, &mut agents).unwrap()
        };
        let plain = run(&Checks::default());
        let checked =
            run(&Checks { midline: Some(coordinator::midline::MidlinePlan::default()), ..Default::default() });
        let tol = coordinator::midline::MidlinePlan::default().tolerance_mm;
        let lateral = |cs: &[Case]| cs.iter().map(|c| c.offset.lateral_mm).collect::<Vec<_>>();
        assert!(lateral(&plain).iter().any(|l| l.abs() > 2.0 * tol), "{:?}", lateral(&plain));
        assert!(lateral(&checked).iter().all(|l| l.abs() <= tol), "{:?}", lateral(&checked));
    }

    /// Without the recognizer the coordinator must reproduce the environment's own episode
    /// (same hierarchical step, convergence, limit and off-patient end) for the same actions.
    #[test]
    fn rl_only_through_the_coordinator_equals_the_environment_episode() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let env_cfg = EnvConfig { asr: false, stop_at_goal: false, obs_size: 30, ..Default::default() };
        let cfg = Config { use_recognizer: false, step: env_cfg.step, ..Default::default() };
        let mut env = NavEnv::new(&ph, StdView::Psap, env_cfg).unwrap();
        let mut starts = Rng::new(4);
        let mut ends = std::collections::BTreeMap::<String, usize>::new();
        for k in 0..8u64 {
            let start = env.random_start(&mut starts);
            // Actions drawn from the observation's bytes and a counter: the same sequence on
            // both paths as long as the observations agree.
            let pick = |obs: &[u8], n: &mut u64| {
                *n += 1;
                let h = obs.iter().step_by(7).fold(*n ^ k, |h, &b| h.wrapping_mul(31).wrapping_add(b as u64));
                (h % 10) as usize
            };
            let mut n = 0;
            let mut obs = env.reset_at(start);
            let (pose, steps, end) = loop {
                let (o, info) = env.step(Action::from_index(pick(&obs, &mut n)).unwrap());
                obs = o;
                if let Some(e) = info.end {
                    break (env.pose(), env.steps(), e);
                }
            };
            *ends.entry(format!("{end:?}")).or_default() += 1;
            let mut n2 = 0;
            let mut policy = |o: &[u8]| pick(o, &mut n2);
            let mut never = |_: &[u8]| -> [f64; 4] { unreachable!("no recognizer") };
            let ep = episode(&mut env, start, cfg, StdView::Psap, &mut policy, &mut never).unwrap();
            assert_eq!(ep.finish.steps as usize, steps, "start {k}: steps ({end:?})");
            let (d, t) = ep.finish.final_pose.distance(&pose);
            assert!(d < 1e-9 && t < 1e-9, "start {k}: final pose differs by {d} m, {t} rad ({end:?})");
        }
        eprintln!("episode ends: {ends:?}");
    }
}

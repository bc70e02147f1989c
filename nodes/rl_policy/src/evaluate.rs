//! The Table III protocol (paper IV-B): for each test volume and view, episodes from 3 random
//! starts; final position error (mm), orientation error (°) and SSIM of the final image with
//! the reference view; mean ± std per view and over the views.

use crate::env::{EnvConfig, NavEnv};
use serde::Serialize;
use sim_probe::noise::Rng;
use sim_probe::{Action, Phantom, StdView};

/// Who moves the probe.
pub enum Mover<'a> {
    /// Uniformly random actions.
    Random,
    /// The supervised policy (knows the goal).
    Supervised,
    /// A policy: observation (4 × S × S) → action index.
    Policy(&'a mut dyn FnMut(&[u8]) -> usize),
}

#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub volume: usize,
    pub view: StdView,
    pub d_mm: f64,
    pub theta_deg: f64,
    pub ssim: f64,
    pub steps: usize,
    /// Errors of the start pose: where an episode began, for reading failures by start.
    pub start_d_mm: f64,
    pub start_theta_deg: f64,
    /// Every step of the episode (empty where the mover's path keeps none, as through the
    /// coordinator).
    #[serde(skip)]
    pub trace: Vec<TraceStep>,
}

/// One step of an episode: the errors and step size before it, the action taken, and what
/// the supervised policy would have done from the same pose (so a trace shows where a
/// policy leaves the supervised path, e.g. rotating back and forth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceStep {
    pub d_mm: f64,
    pub theta_deg: f64,
    pub step_mm: f64,
    pub action: Action,
    pub supervised: Action,
}

/// Runs one episode from `start` (stop at goal off: the step rule or the limit ends it);
/// returns the trace, one entry per step taken.
pub fn run_episode(env: &mut NavEnv, start: sim_probe::Pose, mover: &mut Mover, rng: &mut Rng) -> Vec<TraceStep> {
    let mut obs = env.reset_at(start);
    let mut trace = vec![];
    loop {
        let supervised = env.supervised_action();
        let a = match mover {
            Mover::Random => (rng.next_u64() % 10) as usize,
            Mover::Supervised => supervised.index(),
            Mover::Policy(f) => f(&obs),
        };
        let action = Action::from_index(a).expect("0…9");
        let (d, t) = env.pose().distance(&env.goal);
        trace.push(TraceStep {
            d_mm: d * 1000.0,
            theta_deg: t.to_degrees(),
            step_mm: env.step_sizes().0,
            action,
            supervised,
        });
        let (next, info) = env.step(action);
        obs = next;
        if info.end.is_some() {
            return trace;
        }
    }
}

/// The random source of the starts for volume `v` and `view`: every method draws the same.
pub fn starts_rng(seed: u64, v: usize, view: StdView) -> Rng {
    Rng::new(seed ^ (v as u64 * 7919) ^ view as u64)
}

/// The protocol's loop: for each volume, `starts` random starts (seeded by volume, so every
/// method sees the same starts); `episode` runs one acquisition from a start and leaves the
/// environment at the final pose (its image rendered), returning the steps taken and the
/// trace it kept (may be empty); the final pose and image are scored against the view.
pub fn protocol(
    phantoms: &[Phantom],
    view: StdView,
    cfg: EnvConfig,
    starts: usize,
    seed: u64,
    mut episode: impl FnMut(&mut NavEnv, sim_probe::Pose, &mut Rng) -> Result<(usize, Vec<TraceStep>), String>,
) -> Result<Vec<Case>, String> {
    let cfg = EnvConfig { stop_at_goal: false, ..cfg };
    let imaging = sim_probe::ImagingParams::default();
    let mut out = vec![];
    for (v, ph) in phantoms.iter().enumerate() {
        let mut env = NavEnv::new(ph, view, cfg)?;
        let slicer = sim_probe::Slicer::new(&ph.volume);
        let reference = slicer.slice(&ph.view(view), &imaging);
        let mut starts_rng = starts_rng(seed, v, view);
        let mut act_rng = Rng::new(seed ^ 0xac7 ^ v as u64);
        for _ in 0..starts {
            let start = env.random_start(&mut starts_rng);
            let (d0, t0) = start.distance(&env.goal);
            let (steps, trace) = episode(&mut env, start, &mut act_rng)?;
            let (d, t) = env.pose().distance(&env.goal);
            let ssim = sim_probe::ssim::ssim(&reference, env.image(), 150, 150);
            out.push(Case {
                volume: v,
                view,
                d_mm: d * 1000.0,
                theta_deg: t.to_degrees(),
                ssim,
                steps,
                start_d_mm: d0 * 1000.0,
                start_theta_deg: t0.to_degrees(),
                trace,
            });
        }
    }
    Ok(out)
}

/// Evaluates a mover on `phantoms` for `view` with the environment's own episodes.
pub fn evaluate_view(
    phantoms: &[Phantom],
    view: StdView,
    cfg: EnvConfig,
    starts: usize,
    seed: u64,
    mover: &mut Mover,
) -> Result<Vec<Case>, String> {
    protocol(phantoms, view, cfg, starts, seed, |env, start, rng| {
        let trace = run_episode(env, start, mover, rng);
        Ok((trace.len(), trace))
    })
}

/// Mean and (population) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// One method's Table III row group: per view and averaged.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub method: String,
    pub view: String,
    pub d_mm: (f64, f64),
    pub theta_deg: (f64, f64),
    pub ssim: (f64, f64),
    pub cases: usize,
}

pub fn summarize(method: &str, cases: &[Case]) -> Vec<Summary> {
    let mut out = vec![];
    let row = |name: &str, c: Vec<&Case>| Summary {
        method: method.into(),
        view: name.into(),
        d_mm: mean_std(&c.iter().map(|c| c.d_mm).collect::<Vec<_>>()),
        theta_deg: mean_std(&c.iter().map(|c| c.theta_deg).collect::<Vec<_>>()),
        ssim: mean_std(&c.iter().map(|c| c.ssim).collect::<Vec<_>>()),
        cases: c.len(),
    };
    for v in StdView::ALL {
        let c: Vec<&Case> = cases.iter().filter(|c| c.view == v).collect();
        if !c.is_empty() {
            out.push(row(v.name(), c));
        }
    }
    out.push(row("average", cases.iter().collect()));
    out
}

pub fn markdown(rows: &[Summary]) -> String {
    let mut t = String::from(
        "| method | view | position error (mm) | orientation error (°) | SSIM | cases |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        t += &format!(
            "| {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.3} ± {:.3} | {} |\n",
            r.method, r.view, r.d_mm.0, r.d_mm.1, r.theta_deg.0, r.theta_deg.1, r.ssim.0, r.ssim.1, r.cases
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_closed_form() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-12 && (s - 1.25f64.sqrt()).abs() < 1e-12);
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn the_supervised_reference_beats_random_on_a_small_phantom() {
        let ph =
            Phantom::generate(&sim_probe::PhantomSpec { size: sim_probe::PhantomSize::Small, ..Default::default() })
                .unwrap();
        let cfg = EnvConfig { asr: false, ..Default::default() };
        let phs = [ph];
        let sup = evaluate_view(&phs, StdView::Psl, cfg, 3, 1, &mut Mover::Supervised).unwrap();
        let rnd = evaluate_view(&phs, StdView::Psl, cfg, 3, 1, &mut Mover::Random).unwrap();
        let s = summarize("supervised", &sup);
        let r = summarize("random", &rnd);
        assert_eq!(s.len(), 2);
        assert!(s[0].d_mm.0 < 2.0, "{:?}", s[0]);
        assert!(r[0].d_mm.0 > s[0].d_mm.0 + 5.0, "{:?} vs {:?}", r[0], s[0]);
        assert!(s[0].ssim.0 > r[0].ssim.0);
        assert!(markdown(&s).contains("| supervised | PSL |"));
        // Both movers start from the same poses, and the supervised one ends nearer than it began.
        for (a, b) in sup.iter().zip(&rnd) {
            assert_eq!((a.start_d_mm, a.start_theta_deg), (b.start_d_mm, b.start_theta_deg));
            assert!(a.start_d_mm.is_finite() && (0.0..=180.0).contains(&a.start_theta_deg));
            assert!(a.d_mm < a.start_d_mm, "{a:?}");
        }
        // The trace has one row per step, starts at the start's errors, and the supervised
        // mover's actions are the supervised policy's.
        for c in sup.iter().chain(&rnd) {
            assert_eq!(c.trace.len(), c.steps);
            assert!((c.trace[0].d_mm - c.start_d_mm).abs() < 1e-6, "{:?} vs {c:?}", c.trace[0]);
            assert!((c.trace[0].theta_deg - c.start_theta_deg).abs() < 1e-6);
            assert_eq!(c.trace[0].step_mm, cfg.start_step_mm);
            assert!(c.trace.iter().all(|t| t.step_mm >= 1.0 && t.step_mm <= cfg.start_step_mm));
        }
        assert!(sup.iter().flat_map(|c| &c.trace).all(|t| t.action == t.supervised));
        let rnd_agree = rnd.iter().flat_map(|c| &c.trace).filter(|t| t.action == t.supervised).count();
        let rnd_steps: usize = rnd.iter().map(|c| c.steps).sum();
        // Random actions match the supervised one about one time in ten.
        assert!(rnd_agree * 4 < rnd_steps, "{rnd_agree} of {rnd_steps}");
    }
}

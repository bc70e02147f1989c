//! The Table III protocol (paper IV-B): for each test volume and view, episodes from 3 random
//! starts; final position error (mm), orientation error (°) and SSIM of the final image with
//! the reference view; mean ± std per view and over the views.

use crate::env::{EnvConfig, NavEnv};
use scan_model::Rng;
use serde::Serialize;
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
    /// The start pose's offset from the goal in the anatomy's frame (which side it came from).
    pub start_offset: Offset,
    /// The final pose's offset from the goal in the anatomy's frame.
    pub offset: Offset,
    /// Why the episode ended where it did.
    pub outcome: EndClass,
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

/// A pose's offset from the goal in the anatomy's frame (the session's yaw taken out): `lateral`
/// across the spine and `along` it (mm, cranial positive), and the yaw about the vertical
/// (degrees, in (−180, 180]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Offset {
    pub lateral_mm: f64,
    pub along_mm: f64,
    pub yaw_deg: f64,
}

/// What the final pose of an episode is, in the order the classes are tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
pub enum EndClass {
    /// ≤ 5 mm and ≤ 5° (the paper's success).
    Reached,
    /// The position is within 5 mm; only the orientation is off.
    OrientationOnly,
    /// PSL and PSAP: on the other side's site (lateral within 7.5 mm of the goal mirrored
    /// across the midline, at the goal's level).
    MirrorSide,
    /// Along the spine within a quarter pitch of a whole number (≠ 0) of vertebral pitches
    /// from the goal, and laterally within 7.5 mm: the view at another level.
    WrongLevel,
    Other,
}

impl EndClass {
    pub const ALL: [EndClass; 5] =
        [EndClass::Reached, EndClass::OrientationOnly, EndClass::MirrorSide, EndClass::WrongLevel, EndClass::Other];
    pub fn name(self) -> &'static str {
        match self {
            EndClass::Reached => "reached",
            EndClass::OrientationOnly => "orientation only",
            EndClass::MirrorSide => "mirror side",
            EndClass::WrongLevel => "wrong level",
            EndClass::Other => "other",
        }
    }
}

/// The offset of `p` from `goal` in the anatomy's frame of `ph` ([`Phantom::to_anatomy`]).
pub fn anatomy_offset(ph: &Phantom, goal: &sim_probe::Pose, p: &sim_probe::Pose) -> Offset {
    let (lateral_mm, along_mm) = ph.to_anatomy(
        (p.translation[0] - goal.translation[0]) * 1000.0,
        (p.translation[1] - goal.translation[1]) * 1000.0,
    );
    // The probe's x axis (its image's lateral direction) projected on the table.
    let heading = |q: &sim_probe::Pose| q.rotation.0[1][0].atan2(q.rotation.0[0][0]);
    let mut yaw = (heading(p) - heading(goal)).to_degrees();
    yaw -= 360.0 * ((yaw + 180.0) / 360.0).floor();
    if yaw == -180.0 {
        yaw = 180.0;
    }
    Offset { lateral_mm, along_mm, yaw_deg: yaw }
}

/// Classifies a final pose: `off` from the goal, errors `d_mm` / `theta_deg`, the goal's
/// lateral offset from the midline (`goal_lateral_mm`, the TSP goal's line: 0 for TSP) and
/// the subject's vertebral pitch.
pub fn classify(off: Offset, d_mm: f64, theta_deg: f64, goal_lateral_mm: f64, pitch_mm: f64) -> EndClass {
    if d_mm <= 5.0 && theta_deg <= 5.0 {
        return EndClass::Reached;
    }
    if d_mm <= 5.0 {
        return EndClass::OrientationOnly;
    }
    let k = (off.along_mm / pitch_mm).round();
    let level_off = (off.along_mm - k * pitch_mm).abs() <= 0.25 * pitch_mm;
    // The final lateral position from the midline is goal + offset; mirrored it is −goal.
    let mirrored = (goal_lateral_mm + off.lateral_mm + goal_lateral_mm).abs() <= 7.5;
    if goal_lateral_mm.abs() >= 5.0 && mirrored && level_off && k == 0.0 {
        return EndClass::MirrorSide;
    }
    if k != 0.0 && level_off && off.lateral_mm.abs() <= 7.5 {
        return EndClass::WrongLevel;
    }
    EndClass::Other
}

/// The outcome of a final pose on `ph` for `view`.
pub fn outcome_on(ph: &Phantom, view: StdView, p: &sim_probe::Pose) -> (Offset, EndClass) {
    let goal = ph.view(view);
    let off = anatomy_offset(ph, &goal, p);
    let (d, t) = p.distance(&goal);
    let mid = anatomy_offset(ph, &ph.view(StdView::Tsp), &goal).lateral_mm;
    (off, classify(off, d * 1000.0, t.to_degrees(), mid, ph.anatomy.pitch))
}

/// The median of `v` (NaN when empty; the mean of the middle two for an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The outcome classes per view: counts and shares, one table per method; then the median
/// signed final offset in the anatomy's frame, which shows a drift all cases share (a mean
/// error hides its sign).
pub fn outcome_markdown(method: &str, cases: &[Case]) -> String {
    let mut t = format!("| {method} | cases |");
    for o in EndClass::ALL {
        t += &format!(" {} |", o.name());
    }
    t += " median lateral (mm) | median along, cranial + (mm) | median yaw (°) |";
    t += "\n|---|---|";
    t += &"---|".repeat(EndClass::ALL.len() + 3);
    t += "\n";
    for v in StdView::ALL {
        let c: Vec<&Case> = cases.iter().filter(|c| c.view == v).collect();
        if c.is_empty() {
            continue;
        }
        t += &format!("| {} | {} |", v.name(), c.len());
        for o in EndClass::ALL {
            let n = c.iter().filter(|c| c.outcome == o).count();
            t += &format!(" {n} ({:.0} %) |", 100.0 * n as f64 / c.len() as f64);
        }
        let med = |f: fn(&Offset) -> f64| median(c.iter().map(|c| f(&c.offset)).collect());
        t += &format!(" {:+.1} | {:+.1} | {:+.1} |\n", med(|o| o.lateral_mm), med(|o| o.along_mm), med(|o| o.yaw_deg));
    }
    t
}

/// The spread over volumes, one row per view: the per-volume mean position error (mm) —
/// its mean, standard deviation, minimum, median and maximum — and the lowest and highest
/// per-volume reached share. In the population setting each volume is its own subject, so
/// this is the spread over subjects.
pub fn volume_markdown(method: &str, cases: &[Case]) -> String {
    let mut t = format!(
        "| {method} | volumes | mean of the volume means (mm) | SD | min | median | max | reached, lowest–highest volume |\n|---|---|---|---|---|---|---|---|\n"
    );
    for v in StdView::ALL {
        let mut vols: Vec<usize> = cases.iter().filter(|c| c.view == v).map(|c| c.volume).collect();
        vols.sort_unstable();
        vols.dedup();
        if vols.is_empty() {
            continue;
        }
        let (mut means, mut reached) = (vec![], vec![]);
        for &k in &vols {
            let c: Vec<&Case> = cases.iter().filter(|c| c.view == v && c.volume == k).collect();
            means.push(c.iter().map(|c| c.d_mm).sum::<f64>() / c.len() as f64);
            reached.push(c.iter().filter(|c| c.outcome == EndClass::Reached).count() as f64 / c.len() as f64);
        }
        let (m, sd) = mean_std(&means);
        let lo_hi = |x: &[f64]| x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
        let ((min, max), (rlo, rhi)) = (lo_hi(&means), lo_hi(&reached));
        t += &format!(
            "| {} | {} | {m:.2} | {sd:.2} | {min:.2} | {:.2} | {max:.2} | {:.0}–{:.0} % |\n",
            v.name(),
            vols.len(),
            median(means.clone()),
            100.0 * rlo,
            100.0 * rhi
        );
    }
    t
}

/// Orientation-error bands (°) of [`turn_markdown`].
pub const TURN_BANDS: [(f64, f64); 5] = [(0.0, 5.0), (5.0, 15.0), (15.0, 45.0), (45.0, 90.0), (90.0, 180.1)];

/// Per view and band of orientation error before the step: the steps, the share where the
/// mover took the supervised policy's action, the share it turned (RZ±), and, of the steps
/// where the supervised policy turns, the share the mover turned the same way (which way to
/// turn is what an image leaves ambiguous). From the traces; methods without them (the +dl
/// ones, through the coordinator) give an empty string.
pub fn turn_markdown(method: &str, cases: &[Case]) -> String {
    let turn = |a: Action| match a {
        Action::RotZPos => 1,
        Action::RotZNeg => -1,
        _ => 0,
    };
    let share = |n: usize, of: usize| {
        if of == 0 { "–".to_string() } else { format!("{:.0} %", 100.0 * n as f64 / of as f64) }
    };
    let mut t = String::new();
    for v in StdView::ALL {
        let steps: Vec<&TraceStep> = cases.iter().filter(|c| c.view == v).flat_map(|c| &c.trace).collect();
        if steps.is_empty() {
            continue;
        }
        if t.is_empty() {
            t = format!(
                "| {method} | orientation error (°) | steps | supervised action | RZ± | where the supervised policy turns: the same way |\n|---|---|---|---|---|---|\n"
            );
        }
        for (lo, hi) in TURN_BANDS {
            let b: Vec<&&TraceStep> = steps.iter().filter(|s| (lo..hi).contains(&s.theta_deg)).collect();
            if b.is_empty() {
                continue;
            }
            let same = b.iter().filter(|s| s.action == s.supervised).count();
            let turns = b.iter().filter(|s| turn(s.action) != 0).count();
            let sup_turns: Vec<_> = b.iter().filter(|s| turn(s.supervised) != 0).collect();
            let same_way = sup_turns.iter().filter(|s| turn(s.action) == turn(s.supervised)).count();
            t += &format!(
                "| {} | {lo:.0}–{:.0} | {} | {} | {} | {} of {} |\n",
                v.name(),
                hi.floor(),
                b.len(),
                share(same, b.len()),
                share(turns, b.len()),
                share(same_way, sup_turns.len()),
                sup_turns.len()
            );
        }
    }
    t
}

/// The random source of the starts for volume `v` and `view`: every method draws the same.
pub fn starts_rng(seed: u64, v: usize, view: StdView) -> Rng {
    Rng::new(seed ^ (v as u64 * 7919) ^ view as u64)
}

/// How an evaluation draws its starts: this many per volume, optionally at least (m, rad)
/// from the view (an honest start, not next to it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Starts {
    pub per_volume: usize,
    pub min_away: Option<(f64, f64)>,
}

impl From<usize> for Starts {
    fn from(per_volume: usize) -> Starts {
        Starts { per_volume, min_away: None }
    }
}

/// The protocol's loop: for each volume, `starts` random starts (seeded by volume, so every
/// method sees the same starts); `episode` runs one acquisition from a start and leaves the
/// environment at the final pose (its image rendered), returning the steps taken and the
/// trace it kept (may be empty); the final pose and image are scored against the view.
pub fn protocol(
    phantoms: &[Phantom],
    view: StdView,
    cfg: EnvConfig,
    starts: impl Into<Starts>,
    seed: u64,
    mut episode: impl FnMut(&mut NavEnv, sim_probe::Pose, &mut Rng) -> Result<(usize, Vec<TraceStep>), crate::Error>,
) -> Result<Vec<Case>, crate::Error> {
    let starts: Starts = starts.into();
    let cfg = EnvConfig { stop_at_goal: false, ..cfg };
    let imaging = sim_probe::ImagingParams::default();
    let mut out = vec![];
    for (v, ph) in phantoms.iter().enumerate() {
        let mut env = NavEnv::new(ph, view, cfg)?;
        let slicer = sim_probe::Slicer::new(&ph.volume);
        let reference = slicer.slice(&ph.view(view), &imaging);
        let mut starts_rng = starts_rng(seed, v, view);
        let mut act_rng = Rng::new(seed ^ 0xac7 ^ v as u64);
        for _ in 0..starts.per_volume {
            let start = match starts.min_away {
                None => env.random_start(&mut starts_rng),
                Some((m, r)) => {
                    env.kin.random_upright_away(env.bounds(), &env.goal, m, r, &mut starts_rng).ok_or_else(|| {
                        crate::Error::Run(format!("no start {} mm / {}° from the view", m * 1000.0, r.to_degrees()))
                    })?
                }
            };
            let (d0, t0) = start.distance(&env.goal);
            let start_offset = anatomy_offset(ph, &env.goal, &start);
            let (steps, trace) = episode(&mut env, start, &mut act_rng)?;
            let (d, t) = env.pose().distance(&env.goal);
            let ssim = sim_probe::ssim::ssim(&reference, env.image(), 150, 150);
            let (offset, outcome) = outcome_on(ph, view, &env.pose());
            out.push(Case {
                volume: v,
                view,
                d_mm: d * 1000.0,
                theta_deg: t.to_degrees(),
                ssim,
                steps,
                start_d_mm: d0 * 1000.0,
                start_theta_deg: t0.to_degrees(),
                start_offset,
                offset,
                outcome,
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
    starts: impl Into<Starts>,
    seed: u64,
    mover: &mut Mover,
) -> Result<Vec<Case>, crate::Error> {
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
    /// Share of the cases that reached the view (≤ 5 mm and ≤ 5°).
    pub reached: f64,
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
        reached: c.iter().filter(|c| c.outcome == EndClass::Reached).count() as f64 / c.len().max(1) as f64,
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
        "| method | view | position error (mm) | SE | orientation error (°) | SE | SSIM | reached | cases |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let se = |sd: f64| sd / (r.cases as f64).sqrt();
        t += &format!(
            "| {} | {} | {:.2} ± {:.2} | {:.2} | {:.2} ± {:.2} | {:.2} | {:.3} ± {:.3} | {:.0} % | {} |\n",
            r.method,
            r.view,
            r.d_mm.0,
            r.d_mm.1,
            se(r.d_mm.1),
            r.theta_deg.0,
            r.theta_deg.1,
            se(r.theta_deg.1),
            r.ssim.0,
            r.ssim.1,
            100.0 * r.reached,
            r.cases
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_volume_table_gives_the_spread_of_the_volume_means() {
        let case = |volume: usize, d_mm: f64| {
            let off = Offset { lateral_mm: 0.0, along_mm: 0.0, yaw_deg: 0.0 };
            Case {
                volume,
                view: StdView::Tsp,
                d_mm,
                theta_deg: 1.0,
                ssim: 0.9,
                steps: 10,
                start_d_mm: 40.0,
                start_theta_deg: 40.0,
                start_offset: off,
                offset: off,
                outcome: if d_mm <= 5.0 { EndClass::Reached } else { EndClass::Other },
                trace: vec![],
            }
        };
        // Volume means 2, 10 and 30 mm; reached shares 100 %, 50 % and 0 %.
        let cases = [case(0, 1.0), case(0, 3.0), case(1, 4.0), case(1, 16.0), case(2, 30.0), case(2, 30.0)];
        let t = volume_markdown("rl", &cases);
        let sd = (((2.0f64 - 14.0).powi(2) + 4.0f64.powi(2) + 16.0f64.powi(2)) / 3.0).sqrt();
        let row = format!("| TSP | 3 | 14.00 | {sd:.2} | 2.00 | 10.00 | 30.00 | 0–100 % |");
        assert!(t.contains(&row), "{t}\nwanted {row}");
        assert_eq!(t.lines().count(), 3, "a header, a rule and one view: {t}");
    }

    #[test]
    fn mean_std_closed_form() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-12 && (s - 1.25f64.sqrt()).abs() < 1e-12);
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn the_turn_table_counts_steps_by_band_and_the_sign_of_the_turn() {
        let st = |theta_deg: f64, action: Action, supervised: Action| TraceStep {
            d_mm: 10.0,
            theta_deg,
            step_mm: 5.0,
            action,
            supervised,
        };
        use Action::{RotZNeg as N, RotZPos as P, TransXPos as X};
        let trace = vec![
            // 15–45°: the supervised policy turns in all four; the mover twice the same way,
            // once the other way, once not at all.
            st(20.0, P, P),
            st(30.0, P, N),
            st(40.0, N, N),
            st(44.9, X, P),
            // 0–5°: one step, the supervised action, no turn.
            st(1.0, X, X),
            // 90–180° (180° included).
            st(180.0, P, N),
        ];
        let case = Case {
            volume: 0,
            view: StdView::Tsp,
            d_mm: 1.0,
            theta_deg: 1.0,
            ssim: 0.5,
            steps: trace.len(),
            start_d_mm: 30.0,
            start_theta_deg: 90.0,
            start_offset: Offset { lateral_mm: 0.0, along_mm: 30.0, yaw_deg: 90.0 },
            offset: Offset { lateral_mm: 0.0, along_mm: 0.0, yaw_deg: 0.0 },
            outcome: EndClass::Reached,
            trace,
        };
        let t = turn_markdown("rl+asr", std::slice::from_ref(&case));
        assert!(t.contains("| TSP | 15–45 | 4 | 50 % | 75 % | 50 % of 4 |"), "{t}");
        assert!(t.contains("| TSP | 0–5 | 1 | 100 % | 0 % | – of 0 |"), "{t}");
        assert!(t.contains("| TSP | 90–180 | 1 | 0 % | 100 % | 0 % of 1 |"), "{t}");
        assert!(!t.contains("5–15") && !t.contains("PSL"), "empty bands and views are left out: {t}");
        // No traces (the coordinator's methods): nothing.
        assert_eq!(turn_markdown("rl+asr+dl", &[Case { trace: vec![], ..case }]), "");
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
            assert_eq!(c.trace[0].step_mm, cfg.step.start_step_mm);
            assert!(c.trace.iter().all(|t| t.step_mm >= 1.0 && t.step_mm <= cfg.step.start_step_mm));
        }
        assert!(sup.iter().flat_map(|c| &c.trace).all(|t| t.action == t.supervised));
        let rnd_agree = rnd.iter().flat_map(|c| &c.trace).filter(|t| t.action == t.supervised).count();
        let rnd_steps: usize = rnd.iter().map(|c| c.steps).sum();
        // Random actions match the supervised one about one time in ten.
        assert!(rnd_agree * 4 < rnd_steps, "{rnd_agree} of {rnd_steps}");
    }

    #[test]
    fn final_poses_are_classed_by_their_offset_in_the_anatomy() {
        use sim_probe::{Mat3, Pose};
        let spec = sim_probe::PhantomSpec { size: sim_probe::PhantomSize::Small, session: 1, ..Default::default() };
        let ph = Phantom::generate(&spec).unwrap();
        assert!(ph.session.yaw_deg.abs() > 0.1, "a session with a yaw, so the frame matters");
        let (sn, cs) = ph.session.yaw_deg.to_radians().sin_cos();
        let pitch = ph.anatomy.pitch;
        // `goal` moved by (lateral, along) mm in the anatomy and turned by `yaw` degrees.
        let moved = |goal: &Pose, lat: f64, along: f64, yaw: f64| {
            let (dx, dy) = (cs * lat - sn * along, sn * lat + cs * along);
            let t = goal.translation;
            Pose {
                rotation: Mat3::from_axis_angle([0.0, 0.0, 1.0], yaw.to_radians()).mul(&goal.rotation),
                translation: [t[0] + dx / 1000.0, t[1] + dy / 1000.0, t[2]],
            }
        };
        let psl = ph.view(StdView::Psl);
        let tsp = ph.view(StdView::Tsp);
        let off = anatomy_offset(&ph, &psl, &moved(&psl, 3.0, -7.0, 30.0));
        assert!((off.lateral_mm - 3.0).abs() < 1e-9 && (off.along_mm + 7.0).abs() < 1e-9, "{off:?}");
        assert!((off.yaw_deg - 30.0).abs() < 1e-6, "{off:?}");
        assert!((anatomy_offset(&ph, &psl, &moved(&psl, 0.0, 0.0, -170.0)).yaw_deg + 170.0).abs() < 1e-6);
        let class = |v: StdView, p: &Pose| outcome_on(&ph, v, p).1;
        assert_eq!(class(StdView::Psl, &psl), EndClass::Reached);
        assert_eq!(class(StdView::Psl, &moved(&psl, 2.0, 2.0, 3.0)), EndClass::Reached);
        assert_eq!(class(StdView::Psl, &moved(&psl, 2.0, 2.0, 20.0)), EndClass::OrientationOnly);
        for k in [-2.0, -1.0, 1.0] {
            assert_eq!(class(StdView::Tsp, &moved(&tsp, 1.0, k * pitch + 3.0, 0.0)), EndClass::WrongLevel, "{k}");
            assert_eq!(class(StdView::Psl, &moved(&psl, -2.0, k * pitch, 10.0)), EndClass::WrongLevel, "{k}");
        }
        assert_eq!(class(StdView::Tsp, &moved(&tsp, 0.0, 0.5 * pitch, 0.0)), EndClass::Other);
        assert_eq!(class(StdView::Tsp, &moved(&tsp, 15.0, pitch, 0.0)), EndClass::Other);
        // PSL mirrored across the midline (the TSP line): the other side's site.
        let g = anatomy_offset(&ph, &tsp, &psl).lateral_mm;
        assert!(g.abs() > 5.0, "PSL lies off the midline: {g}");
        assert_eq!(class(StdView::Psl, &moved(&psl, -2.0 * g + 2.0, 1.0, 0.0)), EndClass::MirrorSide);
        assert_eq!(class(StdView::Psl, &moved(&psl, -g, 1.0, 0.0)), EndClass::Other, "on the midline");
        // The protocol records the class of each case.
        let sup =
            evaluate_view(std::slice::from_ref(&ph), StdView::Tsp, EnvConfig::default(), 2, 1, &mut Mover::Supervised)
                .unwrap();
        for c in &sup {
            assert_eq!(c.outcome, classify(c.offset, c.d_mm, c.theta_deg, 0.0, pitch), "{c:?}");
            let d = (c.offset.lateral_mm.powi(2) + c.offset.along_mm.powi(2)).sqrt();
            assert!(d <= c.d_mm + 1e-9, "the offset on the table is part of the distance: {c:?}");
            let d0 = (c.start_offset.lateral_mm.powi(2) + c.start_offset.along_mm.powi(2)).sqrt();
            assert!(d0 <= c.start_d_mm + 1e-9 && d0 > 0.0, "so is the start's: {c:?}");
        }
        let table = outcome_markdown("supervised", &sup);
        assert!(table.contains("| TSP | 2 |") && table.contains("wrong level"), "{table}");
        // The medians of the signed offsets: three cases 4, −1, 10 mm along give +4.0.
        let along = |a: f64| Case { offset: Offset { lateral_mm: -a, along_mm: a, yaw_deg: 0.5 }, ..sup[0].clone() };
        let three = [along(4.0), along(-1.0), along(10.0)];
        let table = outcome_markdown("m", &three);
        assert!(table.contains("| -4.0 | +4.0 | +0.5 |"), "{table}");
        assert_eq!(median(vec![3.0, 1.0, 2.0, 10.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }
}

use super::*;
use scan_model::{Mat3, StepConfig};

const MS: Nanos = 1_000_000;

/// A flat patient at z = 0: actions as the probe kinematics apply them, tilt limit 30°.
struct Flat;

fn upright(x: f64, y: f64, yaw_deg: f64) -> Pose {
    let r = Mat3::from_axis_angle([0.0, 0.0, 1.0], yaw_deg.to_radians());
    let down = Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
    Pose::new(r.mul(&down), [x, y, 0.0])
}

impl Patient for Flat {
    fn apply(&self, pose: &Pose, action: Action, trans_m: f64, rot_rad: f64) -> (Pose, Outcome) {
        let n = pose.compose(&action.transform(trans_m, rot_rad));
        let n = Pose::new(n.rotation.orthonormalized(), [n.translation[0], n.translation[1], 0.0]);
        if n.tilt() > 30f64.to_radians() + 1e-12 { (*pose, Outcome::TiltLimited) } else { (n, Outcome::Moved) }
    }
    fn random_pose(&self, _from: &Pose, rng: &mut Rng) -> Vec<Pose> {
        vec![upright(rng.range(-0.05, 0.05), rng.range(-0.05, 0.05), rng.range(0.0, 360.0))]
    }
}

/// A machine with a clock and the probe following every target at once.
struct Rig {
    m: Machine<Flat>,
    now: Nanos,
    out: Vec<Output>,
}

impl Rig {
    fn new(cfg: Config) -> Rig {
        let mut r = Rig { m: Machine::new(cfg, Flat).unwrap(), now: 1_000 * MS, out: vec![] };
        r.feed(Event::Pose { stamp: r.now, pose: upright(0.0, 0.0, 0.0) });
        r.feed(Event::Image { stamp: r.now });
        r
    }
    fn tick(&mut self, dt_ms: i64) {
        self.now += dt_ms * MS;
    }
    fn feed(&mut self, e: Event) -> Vec<Output> {
        let o = self.m.handle(self.now, e);
        self.out.extend(o.clone());
        o
    }
    fn goal(&mut self) {
        self.tick(1);
        self.feed(Event::Goal { view: StdView::Psl, max_steps: 0 });
    }
    /// An image now (after any arrival).
    fn image(&mut self) -> Nanos {
        self.tick(33);
        let s = self.now;
        self.feed(Event::Image { stamp: s });
        s
    }
    /// The probe reports the commanded pose.
    fn arrive(&mut self) {
        self.tick(5);
        let t = self.m.target();
        self.feed(Event::Pose { stamp: self.now, pose: t });
    }
    /// Policy and recognizer answer the decision image.
    fn answer(&mut self, stamp: Nanos, action: usize, p_view: f64) {
        self.tick(2);
        self.feed(Event::Decision { stamp, action });
        self.feed(Event::Recognition { stamp, probabilities: [p_view, 0.0, 0.0, 1.0 - p_view] });
    }
    /// One whole step from AwaitImage: image, answers, arrival.
    fn step(&mut self, action: usize, p_view: f64) {
        let s = self.image();
        assert_eq!(self.m.state(), State::Deciding);
        self.answer(s, action, p_view);
        if self.m.state() == State::Moving {
            self.arrive();
        }
    }
    fn finished(&self) -> Vec<&Finish> {
        self.out
            .iter()
            .filter_map(|o| match o {
                Output::Finished(f) => Some(f),
                _ => None,
            })
            .collect()
    }
}

fn quick() -> Config {
    // 1 mm / 1° start: the first convergence ends the search.
    Config { step: StepConfig { start_step_mm: 1.0, start_step_deg: 1.0, ..Default::default() }, ..Default::default() }
}

/// Drives a rig into `s`.
fn rig_in(s: State) -> Rig {
    let mut r = Rig::new(quick());
    match s {
        State::Idle => {}
        State::AwaitImage => r.goal(),
        State::Deciding => {
            r.goal();
            r.image();
        }
        State::Moving => {
            r.goal();
            let st = r.image();
            r.answer(st, 0, 0.0);
        }
        State::Repositioning | State::GoingToCandidate => {
            r.goal();
            // +x, −x, +x, −x: the 4th step makes 3 close pairs → step 0 → end of search.
            let p = if s == State::GoingToCandidate { 0.9 } else { 0.1 };
            for a in [0, 1, 0] {
                r.step(a, p);
            }
            let st = r.image();
            r.answer(st, 1, p);
        }
        State::Stalled => {
            r.goal();
            r.tick(400);
            r.feed(Event::Tick);
        }
        State::Holding => {
            r.goal();
            r.feed(Event::GuardRejected { reason: "test".into(), unreachable: false });
        }
    }
    assert_eq!(r.m.state(), s, "set-up of {s:?}");
    r.out.clear();
    r
}

/// A representative event of each kind for a machine in its present state.
fn event(r: &mut Rig, kind: &str) -> Event {
    let stamp = if r.m.state() == State::Deciding { r.m.decision_image } else { r.now };
    match kind {
        "Goal" => Event::Goal { view: StdView::Psap, max_steps: 0 },
        "Cancel" => Event::Cancel,
        "Pose" => {
            r.tick(5);
            Event::Pose { stamp: r.now, pose: r.m.target() }
        }
        "Image" => {
            r.tick(33);
            Event::Image { stamp: r.now }
        }
        "Decision" => Event::Decision { stamp, action: 2 },
        "Recognition" => Event::Recognition { stamp, probabilities: [0.1, 0.1, 0.1, 0.7] },
        "Tick" => {
            r.tick(1);
            Event::Tick
        }
        "GuardRejected" => Event::GuardRejected { reason: "tilt".into(), unreachable: false },
        "CouplingLost" => Event::CouplingLost { reason: "confidence 0.02".into() },
        _ => unreachable!(),
    }
}

#[test]
fn every_state_and_event_pair_follows_the_table() {
    use State::*;
    // Next state for each (state, event) in Event::KINDS order.
    let table: [(State, [State; 9]); 8] = [
        (Idle, [AwaitImage, Idle, Idle, Idle, Idle, Idle, Idle, Idle, Idle]),
        (Moving, [Moving, Idle, AwaitImage, Moving, Moving, Moving, Moving, Holding, Holding]),
        (AwaitImage, [AwaitImage, Idle, AwaitImage, Deciding, AwaitImage, AwaitImage, AwaitImage, Holding, Holding]),
        (Deciding, [Deciding, Idle, Deciding, Deciding, Deciding, Deciding, Deciding, Holding, Holding]),
        (
            Repositioning,
            [
                Repositioning,
                Idle,
                AwaitImage,
                Repositioning,
                Repositioning,
                Repositioning,
                Repositioning,
                Holding,
                Holding,
            ],
        ),
        (
            GoingToCandidate,
            [
                GoingToCandidate,
                Idle,
                GoingToCandidate,
                GoingToCandidate,
                GoingToCandidate,
                GoingToCandidate,
                GoingToCandidate,
                Holding,
                Holding,
            ],
        ),
        (Stalled, [Stalled, Idle, Stalled, Stalled, Stalled, Stalled, Stalled, Holding, Holding]),
        (Holding, [AwaitImage, Holding, Holding, Holding, Holding, Holding, Idle, Holding, Holding]),
    ];
    assert_eq!(table.map(|t| t.0), State::ALL);
    for (s, next) in table {
        for (k, kind) in Event::KINDS.iter().enumerate() {
            let mut r = rig_in(s);
            let e = event(&mut r, kind);
            assert_eq!(e.kind(), *kind);
            let out = r.feed(e);
            assert_eq!(r.m.state(), next[k], "{s:?} × {kind}: {out:?}");
            let finished: Vec<_> = r.finished().into_iter().map(|f| f.outcome).collect();
            // The side effects that matter: results, holds and targets.
            match (s, *kind) {
                (Idle, "Goal") | (Holding, "Goal") => assert!(finished.is_empty(), "{s:?} × Goal: {out:?}"),
                (_, "Goal") => assert_eq!(finished, [Outcome2::Rejected], "{s:?} × Goal"),
                (Idle | Holding, "Cancel") => assert!(out.is_empty()),
                (_, "Cancel") => {
                    assert_eq!(finished, [Outcome2::Canceled]);
                    assert!(matches!(out[0], Output::Hold { .. }));
                }
                (Idle | Holding, "GuardRejected" | "CouplingLost") => assert!(out.is_empty()),
                (_, "GuardRejected" | "CouplingLost") => {
                    assert_eq!(finished, [Outcome2::Aborted]);
                    assert!(matches!(&out[0], Output::Hold { reason } if !reason.is_empty()));
                    assert!(!r.m.hold_reason().is_empty());
                }
                _ => assert!(finished.is_empty(), "{s:?} × {kind}: {out:?}"),
            }
        }
    }
}

#[test]
fn rl_only_stops_where_the_step_reaches_zero() {
    let mut r = Rig::new(Config { use_recognizer: false, ..quick() });
    r.goal();
    for a in [0, 1, 0] {
        let s = r.image();
        r.tick(2);
        r.feed(Event::Decision { stamp: s, action: a });
        assert_eq!(r.m.state(), State::Moving, "no recognition needed");
        r.arrive();
    }
    let s = r.image();
    r.feed(Event::Decision { stamp: s, action: 1 });
    let f = r.finished();
    assert_eq!(f.len(), 1);
    assert_eq!((f[0].outcome, f[0].steps, f[0].image_stamp), (Outcome2::Succeeded, 4, s));
    // +x −x +x −x from the origin: back at the start.
    assert!(f[0].final_pose.distance(&upright(0.0, 0.0, 0.0)).0 < 1e-12);
    assert_eq!(r.m.state(), State::Idle);
}

#[test]
fn the_last_candidate_is_where_the_scan_ends() {
    let mut r = Rig::new(quick());
    r.goal();
    // Step 1 at the start (no candidate), step 2 at +1 mm x (candidate), then back and forth.
    r.step(0, 0.1);
    r.step(1, 0.9);
    let candidate = r.m.candidates()[0];
    r.step(0, 0.2);
    let s = r.image();
    r.answer(s, 1, 0.3);
    assert_eq!(r.m.state(), State::GoingToCandidate);
    assert_eq!(r.m.target(), candidate);
    // An image before arrival does not count; the first one after it ends the goal.
    r.image();
    assert_eq!(r.m.state(), State::GoingToCandidate);
    r.arrive();
    let s = r.image();
    let f = r.finished();
    assert_eq!(f.len(), 1);
    assert_eq!((f[0].outcome, f[0].image_stamp, f[0].steps), (Outcome2::Succeeded, s, 4));
    assert!(f[0].final_pose.distance(&candidate).0 < 1e-12);
}

#[test]
fn a_far_candidate_is_reached_back_along_the_search_path_in_bounded_moves() {
    // 32°: hops of exactly 30° stay off the bound.
    let mut r = Rig::new(Config { max_move_deg: 32.0, ..Default::default() });
    r.tick(1);
    r.feed(Event::Goal { view: StdView::Psl, max_steps: 16 });
    // The start is the candidate; then 15 turns of 5° about the probe axis end the search 75° away.
    r.step(8, 0.9);
    let candidate = r.m.candidates()[0];
    for _ in 0..14 {
        r.step(8, 0.1);
    }
    let s = r.image();
    r.answer(s, 8, 0.1);
    assert_eq!(r.m.state(), State::GoingToCandidate);
    let mut at = r.m.pose().unwrap();
    assert!((at.distance(&candidate).1.to_degrees() - 75.0).abs() < 1e-9);
    let mut hops = vec![];
    loop {
        let t = r.m.target();
        let (d, th) = at.distance(&t);
        hops.push(th.to_degrees());
        assert!(d <= 0.05 && th.to_degrees() <= 32.0, "hop {d} m / {}°", th.to_degrees());
        assert!(r.finished().is_empty() && hops.len() <= 4, "{hops:?}");
        r.arrive();
        at = t;
        if r.m.target() == t {
            break;
        }
    }
    assert_eq!(hops.len(), 3, "{hops:?}");
    assert!(hops.iter().zip([30.0, 30.0, 15.0]).all(|(h, e)| (h - e).abs() < 1e-6), "{hops:?}");
    assert_eq!(r.m.target(), candidate);
    let s = r.image();
    let f = r.finished();
    assert_eq!((f.len(), f[0].outcome, f[0].image_stamp, f[0].steps), (1, Outcome2::Succeeded, s, 16));
    assert!(f[0].final_pose.distance(&candidate).0 < 1e-12);
}

#[test]
fn retrace_cuts_loops_and_steps_back_pose_by_pose_when_nothing_is_in_reach() {
    // 21 poses 1 mm and 5° apart.
    let path: Vec<Pose> = (0..21).map(|i| upright(i as f64 * 1e-3, 0.0, 5.0 * i as f64)).collect();
    let deg = |d: f64| f64::to_radians(d);
    let w = retrace(&path[20], &path, 0.1, deg(32.0));
    assert_eq!(w, vec![path[14], path[8], path[2], path[0]]);
    // Nothing within 2°: every earlier pose in turn, no zero move first.
    let w = retrace(&path[20], &path, 0.1, deg(2.0));
    assert_eq!(w, path[..20].iter().rev().copied().collect::<Vec<_>>());
    // Out and back: the start is within reach, one move.
    let looped: Vec<Pose> = path[..6].iter().chain(path[..5].iter().rev()).copied().collect();
    assert_eq!(retrace(&looped[10], &looped, 0.1, deg(32.0)), vec![path[0]]);
    // Already at the only pose: one (zero) move, so the machine always has a target.
    assert_eq!(retrace(&path[0], &path[..1], 0.1, deg(32.0)), vec![path[0]]);
    // Translation bounds too: 20 mm in 1 mm steps with 6 mm per move.
    let flat: Vec<Pose> = (0..21).map(|i| upright(i as f64 * 1e-3, 0.0, 0.0)).collect();
    let w = retrace(&flat[20], &flat, 0.0065, deg(32.0));
    assert_eq!(w, vec![flat[14], flat[8], flat[2], flat[0]]);
}

#[test]
fn without_candidates_it_repositions_and_searches_again_then_gives_up_at_the_limit() {
    let mut r = Rig::new(Config { step: StepConfig { max_steps: 6, ..quick().step }, ..quick() });
    r.goal();
    for a in [0, 1, 0] {
        r.step(a, 0.0);
    }
    let s = r.image();
    r.answer(s, 1, 0.0);
    assert_eq!(r.m.state(), State::Repositioning);
    let far = r.m.target();
    r.arrive();
    assert_eq!(r.m.state(), State::AwaitImage);
    assert_eq!(r.m.step_sizes(), (1.0, 1.0), "fresh step sizes after repositioning");
    assert_eq!(r.m.pose().unwrap(), far);
    r.step(4, 0.0);
    let s = r.image();
    r.answer(s, 5, 0.0);
    let f = r.finished();
    assert_eq!(f.len(), 1);
    assert_eq!((f[0].outcome, f[0].steps), (Outcome2::NoCandidate, 6));
}

/// A search move beyond the arm's reach ends the search where the probe is: at the last
/// candidate if any, else a reposition (and another while those are out of reach too); after
/// `MAX_UNREACHABLE` in a row it holds, as on any other refusal.
#[test]
fn an_unreachable_search_move_ends_the_search_where_the_probe_is() {
    let cfg = Config { step: StepConfig { max_steps: 20, ..quick().step }, ..quick() };
    let unreachable = |r: &mut Rig| {
        r.tick(3);
        r.feed(Event::GuardRejected { reason: "no inverse-kinematics solution".into(), unreachable: true })
    };
    // With a candidate: back to it.
    let mut r = Rig::new(cfg);
    r.goal();
    r.step(0, 0.9);
    let cand = r.m.candidates()[0];
    let s = r.image();
    r.answer(s, 0, 0.0);
    assert_eq!(r.m.state(), State::Moving);
    let at = r.m.pose().unwrap();
    let out = unreachable(&mut r);
    assert_eq!(r.m.state(), State::GoingToCandidate, "{out:?}");
    assert!(out.iter().any(|o| matches!(o, Output::Dropped(w) if w.contains("reach"))), "{out:?}");
    assert_eq!(r.m.target(), cand);
    assert!(r.finished().is_empty());
    assert_ne!(at, cand);
    // Without candidates: repositioning; unreachable repositions draw again, until the limit.
    let mut r = Rig::new(cfg);
    r.goal();
    r.step(0, 0.0);
    let s = r.image();
    r.answer(s, 0, 0.0);
    unreachable(&mut r);
    assert_eq!(r.m.state(), State::Repositioning);
    let first = r.m.target();
    unreachable(&mut r);
    assert_eq!(r.m.state(), State::Repositioning);
    assert_ne!(r.m.target(), first, "a new draw");
    for _ in 2..crate::MAX_UNREACHABLE {
        unreachable(&mut r);
        assert_eq!(r.m.state(), State::Repositioning);
    }
    unreachable(&mut r);
    assert_eq!(r.m.state(), State::Holding);
    assert_eq!(r.finished()[0].outcome, Outcome2::Aborted);
    // An arrival resets the count: three more after it still only end searches.
    let mut r = Rig::new(cfg);
    r.goal();
    for _ in 0..2 {
        let s = r.image();
        r.answer(s, 0, 0.0);
        unreachable(&mut r);
        unreachable(&mut r);
        r.arrive();
        assert_eq!(r.m.state(), State::AwaitImage);
    }
    assert!(r.finished().is_empty());
    // Other refusals hold at once.
    let mut r = rig_in(State::Moving);
    r.feed(Event::GuardRejected { reason: "tilt".into(), unreachable: false });
    assert_eq!(r.m.state(), State::Holding);
}

#[test]
fn answers_that_overtake_their_image_are_kept_for_it() {
    let mut r = rig_in(State::Moving);
    r.arrive();
    assert_eq!(r.m.state(), State::AwaitImage);
    // Over DDS the agents may answer image `s` before the coordinator hears of `s` itself.
    r.tick(33);
    let s = r.now;
    r.answer(s, 0, 0.9);
    assert_eq!(r.m.state(), State::AwaitImage);
    let steps = r.m.steps();
    let out = r.feed(Event::Image { stamp: s });
    assert!(out.iter().any(|o| matches!(o, Output::Target(_))), "{out:?}");
    assert_eq!(r.m.state(), State::Moving);
    assert_eq!(r.m.steps(), steps + 1);
    assert_eq!(r.m.candidates().len(), 1, "the early recognition counted");
}

#[test]
fn decisions_belong_to_the_image_taken_after_arrival() {
    let mut r = rig_in(State::Moving);
    // An image taken while moving (before arrival) is not the decision image.
    let early = r.image();
    r.arrive();
    assert_eq!(r.m.state(), State::AwaitImage);
    let late = r.image();
    assert_eq!(r.m.state(), State::Deciding);
    let out = r.feed(Event::Decision { stamp: early, action: 0 });
    assert!(matches!(&out[..], [Output::Dropped(m)] if m.contains("waiting for")), "{out:?}");
    let out = r.feed(Event::Recognition { stamp: early, probabilities: [1.0, 0.0, 0.0, 0.0] });
    assert!(matches!(&out[..], [Output::Dropped(_)]));
    r.answer(late, 0, 0.0);
    assert_eq!(r.m.state(), State::Moving);
    assert_eq!(r.m.steps(), 2);
}

#[test]
fn malformed_and_out_of_order_inputs_are_dropped_with_a_diagnostic() {
    let mut r = rig_in(State::Deciding);
    let before = r.m.pose().unwrap();
    let mut nan = before;
    nan.translation[0] = f64::NAN;
    let out = r.feed(Event::Pose { stamp: r.now + MS, pose: nan });
    assert!(matches!(&out[..], [Output::Dropped(m)] if m.contains("NaN")));
    let out = r.feed(Event::Pose { stamp: r.now - 500 * MS, pose: upright(0.01, 0.0, 0.0) });
    assert!(matches!(&out[..], [Output::Dropped(m)] if m.contains("older")));
    assert_eq!(r.m.pose().unwrap(), before);
    let out = r.feed(Event::Image { stamp: r.now - 500 * MS });
    assert!(matches!(&out[..], [Output::Dropped(m)] if m.contains("not after")));
    let st = r.m.decision_image;
    let out = r.feed(Event::Decision { stamp: st, action: 10 });
    assert!(matches!(&out[..], [Output::Dropped(m)] if m.contains("0…9")));
    let out = r.feed(Event::Recognition { stamp: st, probabilities: [f64::NAN, 0.0, 0.0, 1.0] });
    assert!(matches!(&out[..], [Output::Dropped(_)]));
    assert_eq!(r.m.state(), State::Deciding);
}

#[test]
fn stale_inputs_hold_within_half_a_second_and_abort_when_they_do_not_come_back() {
    let cfg = Config::default();
    let stale_ms = (cfg.stale_s * 1000.0) as i64;
    for stale in ["pose", "image"] {
        let mut r = rig_in(State::AwaitImage);
        let t0 = r.now;
        // The other input keeps coming.
        for k in 1..=12 {
            r.now = t0 + k * 50 * MS;
            if stale == "pose" {
                r.feed(Event::Image { stamp: r.now });
                // An image after arrival makes it decide; answer so it keeps moving.
                if r.m.state() == State::Deciding {
                    let s = r.m.decision_image;
                    r.answer(s, 0, 0.0);
                }
            } else {
                let p = r.m.target();
                r.feed(Event::Pose { stamp: r.now, pose: p });
            }
            r.feed(Event::Tick);
            if k * 50 < stale_ms {
                assert!(r.m.state() != State::Stalled, "{stale}: held after only {} ms", k * 50);
            }
            if k * 50 >= stale_ms + 50 {
                assert_eq!(r.m.state(), State::Stalled, "{stale}: not held after {} ms", k * 50);
            }
        }
        assert!(r.m.hold_reason().contains(stale), "{}", r.m.hold_reason());
        assert!(r.out.iter().any(|o| matches!(o, Output::Hold { .. })), "the probe is held");
        assert!(r.finished().is_empty(), "a stall does not end the goal");
        // Nothing comes back within resume_timeout_s: aborted, with the reason.
        r.tick((cfg.resume_timeout_s * 1000.0) as i64);
        r.feed(Event::Tick);
        assert_eq!(r.m.state(), State::Holding, "{stale}");
        let f = r.finished();
        assert_eq!(f.last().unwrap().outcome, Outcome2::Aborted);
        assert!(f.last().unwrap().message.contains(stale), "{}", f.last().unwrap().message);
        // Goals are refused until the inputs come back.
        r.feed(Event::Goal { view: StdView::Tsp, max_steps: 0 });
        assert_eq!(r.finished().last().unwrap().outcome, Outcome2::Rejected);
    }
}

/// A rig in `state` whose inputs then stop for `gap_ms`, and come back with the probe at `back`.
fn stall_and_return(state: State, gap_ms: i64, back: Option<Pose>) -> Rig {
    let mut r = rig_in(state);
    let held = r.m.pose().unwrap();
    r.tick(gap_ms);
    r.feed(Event::Tick);
    assert_eq!(r.m.state(), State::Stalled, "{state:?}: held");
    r.tick(1);
    let p = back.unwrap_or(held);
    r.feed(Event::Pose { stamp: r.now, pose: p });
    r.feed(Event::Image { stamp: r.now });
    r.feed(Event::Tick);
    r
}

#[test]
fn a_stall_resumes_the_goal_when_the_inputs_return_with_the_probe_where_it_was_held() {
    // Deciding when the inputs stop for 2 s: a new decision on the next image, then on to the end.
    let mut r = stall_and_return(State::Deciding, 2_000, None);
    assert_eq!(r.m.state(), State::AwaitImage);
    assert!(r.out.iter().any(|o| matches!(o, Output::Resumed { reason } if reason.contains("stale"))));
    let before = r.m.steps;
    r.step(0, 0.9);
    assert_eq!(r.m.steps, before + 1, "the goal goes on");
    assert!(r.finished().is_empty());
    // Moving when they stop: the same target is sent again.
    let mut r = rig_in(State::Moving);
    let target = r.m.target();
    let held = r.m.pose().unwrap();
    r.tick(2_000);
    r.feed(Event::Tick);
    r.out.clear();
    r.tick(1);
    r.feed(Event::Pose { stamp: r.now, pose: held });
    r.feed(Event::Image { stamp: r.now });
    r.feed(Event::Tick);
    assert_eq!(r.m.state(), State::Moving);
    assert!(r.out.iter().any(|o| matches!(o, Output::Target(t) if *t == target)), "{:?}", r.out);
    // The probe is elsewhere when they come back: aborted with the reason.
    let r = stall_and_return(State::Deciding, 1_000, Some(upright(0.02, 0.0, 0.0)));
    assert_eq!(r.m.state(), State::Holding);
    assert!(r.finished().last().unwrap().message.contains("moved"), "{:?}", r.finished());
    // At most max_resumes stalls per goal; the next one aborts.
    let cfg = Config { max_resumes: 1, ..quick() };
    let mut r = Rig::new(cfg);
    r.goal();
    for round in 0..2 {
        let held = r.m.pose().unwrap();
        r.tick(500);
        r.feed(Event::Tick);
        if round == 1 {
            assert_eq!(r.m.state(), State::Holding);
            assert!(r.finished().last().unwrap().message.contains("after 1 resumed"), "{:?}", r.finished());
            break;
        }
        r.tick(1);
        r.feed(Event::Pose { stamp: r.now, pose: held });
        r.feed(Event::Image { stamp: r.now });
        r.feed(Event::Tick);
        assert_eq!(r.m.state(), State::AwaitImage);
    }
}

#[test]
fn a_probe_that_does_not_arrive_or_silent_agents_make_it_hold() {
    let mut r = rig_in(State::Moving);
    r.tick(3_100);
    // Inputs still fresh, the target never reached.
    let p = r.m.pose().unwrap();
    r.feed(Event::Pose { stamp: r.now, pose: p });
    r.feed(Event::Image { stamp: r.now });
    r.feed(Event::Tick);
    assert_eq!(r.m.state(), State::Holding);
    assert!(r.m.hold_reason().contains("did not reach"));

    let mut r = rig_in(State::Deciding);
    let s = r.m.decision_image;
    r.feed(Event::Decision { stamp: s, action: 0 });
    for _ in 0..25 {
        r.tick(100);
        let p = r.m.pose().unwrap();
        r.feed(Event::Pose { stamp: r.now, pose: p });
        r.feed(Event::Image { stamp: r.now });
        r.feed(Event::Tick);
        if r.m.state() == State::Holding {
            break;
        }
    }
    // Held (and would return to Idle on the next tick, the inputs being fresh).
    assert_eq!(r.m.state(), State::Holding);
    assert!(r.now - s > 2_000 * MS);
    assert!(r.m.hold_reason().contains("recognizer"), "{}", r.m.hold_reason());
}

#[test]
fn goals_need_inputs_and_configs_are_checked() {
    let mut m = Machine::new(Config::default(), Flat).unwrap();
    let out = m.handle(0, Event::Goal { view: StdView::Psl, max_steps: 0 });
    assert!(matches!(&out[..], [Output::Finished(f)] if f.outcome == Outcome2::Rejected && f.message.contains("pose")));
    for bad in [
        Config { step: StepConfig { max_steps: 0, ..Default::default() }, ..Default::default() },
        Config { step: StepConfig { start_step_mm: 0.0, ..Default::default() }, ..Default::default() },
        Config { stale_s: f64::NAN, ..Default::default() },
        Config { p_candidate: 1.0, ..Default::default() },
        Config { step: StepConfig { close_pairs: 0, ..Default::default() }, ..Default::default() },
        Config { max_move_deg: 0.0, ..Default::default() },
        Config { max_move_mm: f64::NAN, ..Default::default() },
    ] {
        assert!(Machine::new(bad, Flat).is_err(), "{bad:?}");
    }
    // The goal's own step budget wins over the config's.
    let mut r = Rig::new(quick());
    r.tick(1);
    r.feed(Event::Goal { view: StdView::Tsp, max_steps: 1 });
    let s = r.image();
    r.answer(s, 0, 0.0);
    let f = r.finished();
    assert_eq!((f[0].outcome, f[0].steps, f[0].view), (Outcome2::NoCandidate, 1, StdView::Tsp));
}

/// With the robot's bound, a reposition goes to its random pose in moves within it, each sent
/// when the last arrived; the search starts afresh at the last.
#[test]
fn a_far_reposition_goes_in_bounded_moves() {
    use crate::patient::SkinPatient;
    use scan_model::{ProbeKinematics, SkinMap};
    let kin = ProbeKinematics::new(SkinMap {
        x0: 0.0,
        y0: 0.0,
        dx: 0.01,
        dy: 0.01,
        nx: 41,
        ny: 41,
        heights: vec![0.1; 41 * 41],
    });
    let cfg = Config { step: StepConfig { max_steps: 6, ..quick().step }, ..quick() };
    let bound = (0.01, 20f64.to_radians());
    let mut m = Machine::new(cfg, SkinPatient::new(kin.clone(), Some(bound))).unwrap();
    let mut now = 1_000 * MS;
    let start = kin.upright(0.05, 0.05, 0.0);
    m.handle(now, Event::Pose { stamp: now, pose: start });
    m.handle(now, Event::Image { stamp: now });
    m.handle(now, Event::Goal { view: StdView::Psl, max_steps: 0 });
    now += 40 * MS;
    m.handle(now, Event::Image { stamp: now });
    m.handle(now, Event::Decision { stamp: now, action: 0 });
    m.handle(now, Event::Recognition { stamp: now, probabilities: [0.0, 0.0, 0.0, 1.0] });
    // Step 1 sent; a refusal beyond reach ends the search: no candidate, so a reposition.
    let out = m.handle(now, Event::GuardRejected { reason: "ik".into(), unreachable: true });
    assert_eq!(m.state(), State::Repositioning, "{out:?}");
    let mut at = m.pose().unwrap();
    let mut moves = 0;
    while m.state() == State::Repositioning {
        let t = m.target();
        let (d, th) = at.distance(&t);
        assert!(d <= bound.0 + 1e-9 && th <= bound.1 + 1e-9, "move {moves}: {d} m, {th} rad");
        now += 5 * MS;
        m.handle(now, Event::Pose { stamp: now, pose: t });
        (at, moves) = (t, moves + 1);
        assert!(moves < 200);
    }
    assert_eq!(m.state(), State::AwaitImage);
    assert!(moves > 3, "a far draw takes several moves ({moves})");
    assert!((m.pose().unwrap().rotation.col(2)[2] + 1.0).abs() < 1e-9, "ends upright");
}

//! The coordinator node's logic without DDS: its inputs (`/probe/pose`, `/us/image`,
//! `/nav/q_values`, `/view/recognition`, `/scan/status`, the action's goals and cancels, the tick
//! and the heartbeat) go to the [`Machine`], and what it says goes out as messages —
//! `/probe/target_pose`, `/scan/status`, `/viz/markers`, the action's feedback and result.
//! `main.rs` wires an [`Io`] to the runtime; tests wire one to channels. Times in ns (ROS time).

use crate::checks::Checks;
use crate::patient::SkinPatient;
use crate::sweep::{Job, JobEnd, Polled, Worker, route};
use crate::{Event, Finish, Machine, Nanos, Outcome2, Output, State};
use scan_model::msg::{from_msg, to_msg};
use scan_model::{Pose, StdView};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::{Point, PoseStamped, Vector3};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{
    AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, NavigationQ, ScanStatus, ViewRecognition,
};
use sononav_msgs::std_msgs::{ColorRGBA, Header};
use sononav_msgs::visualization_msgs::{Marker, MarkerArray};
use std::collections::VecDeque;

/// Status details of this node start with this; other publishers' holds are guard refusals.
pub const ME: &str = "coordinator: ";

/// One input of the node.
#[derive(Debug, Clone)]
pub enum Input {
    Pose(PoseStamped),
    Image(Image),
    Decision(NavigationQ),
    Recognition(ViewRecognition),
    Status(ScanStatus),
    /// A new goal: the node answers it with [`Io::accept_goal`] or [`Io::reject_goal`].
    Goal(AcquireViewGoal),
    /// A cancel of the goal in progress.
    Cancel,
    /// Timeouts are checked on each.
    Tick,
    /// `/scan/status` and `/viz/markers` beside every change.
    Heartbeat,
}

/// How the node ends a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalEnd {
    Succeeded,
    Aborted,
    Canceled,
}

/// One message the node sends.
#[derive(Debug, Clone)]
pub enum Out {
    /// `/probe/target_pose`.
    Target(PoseStamped),
    /// `/scan/status`.
    Status(ScanStatus),
    /// `/viz/markers`.
    Markers(MarkerArray),
    /// The action's feedback for the goal in progress.
    Feedback(AcquireViewFeedback),
    /// The goal's end and result.
    Result(GoalEnd, AcquireViewResult),
}

/// The node's inputs and outputs.
#[allow(async_fn_in_trait)]
pub trait Io {
    /// The next input; `None` at shutdown.
    async fn recv(&mut self) -> Option<Input>;
    /// ROS time now (ns).
    fn now(&self) -> Nanos;
    fn send(&mut self, out: Out);
    /// Accepts the goal [`Io::recv`] gave; false when it could not be accepted.
    async fn accept_goal(&mut self) -> bool;
    async fn reject_goal(&mut self);
}

/// The node's own settings (the core's are in [`crate::Config`]).
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Poses in and out are in this frame.
    pub world_frame: String,
    /// An image with fewer non-zero pixels than this fraction: probe coupling lost.
    pub min_nonzero: f64,
    /// The checks after each search and the placement at the end ([`crate::checks`]; none =
    /// the paper's workflow). Each sweep image is a robot move ([`crate::sweep`]).
    pub checks: Checks,
    /// The patient's cranial direction in the world (x, y): the sweeps' axis.
    pub cranial: [f64; 2],
}

/// Where a goal with checks is beyond the machine's own search.
enum Phase {
    /// The machine searches: the first search, or the second from where a check moved the probe.
    Search,
    /// A job of the chain runs; its image requests are served by moves.
    Sweep(Worker, Job),
    /// Going where the checks put the probe, then searching again (true) or ending there.
    Going { search: bool },
}

/// A move of the probe for the checks: hops the guard accepts, then the first image after.
struct Move {
    hops: VecDeque<Pose>,
    hop: Pose,
    sent: Nanos,
    arrived: Option<Nanos>,
}

/// A goal with checks: what its searches left, and where it is now.
struct CheckedGoal {
    view: StdView,
    max_steps: u32,
    /// Searches finished, and their steps.
    searches: u32,
    steps: u32,
    /// The last search's outcome, message and end image.
    outcome: Outcome2,
    message: String,
    image_stamp: Nanos,
    phase: Phase,
    mv: Option<Move>,
    /// Sweep images taken, and sweep moves that gave none.
    imaged: u32,
    missed: u32,
}

/// The node: the machine, and what the markers show.
pub struct CoordinatorNode {
    cfg: NodeConfig,
    m: Machine<SkinPatient>,
    /// The patient's skin as points every 5 mm (sent with every 10th marker update).
    skin: Vec<Point>,
    beats: u64,
    /// Decision poses of the current goal.
    trail: Vec<Pose>,
    /// Ground-truth view poses drawn beside the scan (none for a patient without them).
    truth: Vec<Pose>,
    goal_active: bool,
    checked: Option<CheckedGoal>,
}

/// Runs the node until its input ends; a goal in progress is canceled then.
pub async fn run<I: Io>(io: &mut I, node: &mut CoordinatorNode) {
    while let Some(input) = io.recv().await {
        node.on(io, input).await;
    }
    if node.m.state().is_active() {
        node.handle(io, Event::Cancel);
    } else if node.checking() {
        node.end_checked(io, Outcome2::Canceled, "canceled".into());
    }
}

fn status_code(s: State) -> u8 {
    match s {
        State::Idle => ScanStatus::STATE_IDLE,
        State::Moving => ScanStatus::STATE_WAITING_FOR_ARRIVAL,
        State::AwaitImage | State::Deciding => ScanStatus::STATE_NAVIGATING,
        State::Repositioning => ScanStatus::STATE_REPOSITIONING,
        State::GoingToCandidate => ScanStatus::STATE_GOING_TO_CANDIDATE,
        State::Stalled | State::Holding => ScanStatus::STATE_HOLDING,
    }
}

fn point(p: [f64; 3]) -> Point {
    Point { x: p[0], y: p[1], z: p[2] }
}

/// A point given in the probe frame, in the world.
fn at(p: &Pose, v: [f64; 3]) -> Point {
    let r = p.rotation.apply(v);
    point([0, 1, 2].map(|a| p.translation[a] + r[a]))
}

fn color(r: f32, g: f32, b: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a: 1.0 }
}

impl CoordinatorNode {
    /// The skin is sampled every 5 mm for the markers.
    pub fn new(cfg: NodeConfig, m: Machine<SkinPatient>, truth: Vec<Pose>) -> CoordinatorNode {
        let skin = {
            let kin = &m.patient().kin;
            let (bx, by) = kin.skin.bounds();
            let n = |b: [f64; 2]| ((b[1] - b[0]) / 0.005) as usize + 1;
            (0..n(bx))
                .flat_map(|i| (0..n(by)).map(move |j| (bx[0] + i as f64 * 0.005, by[0] + j as f64 * 0.005)))
                .map(|(x, y)| point([x, y, kin.skin.height(x, y)]))
                .collect()
        };
        CoordinatorNode { cfg, m, skin, beats: 0, trail: vec![], truth, goal_active: false, checked: None }
    }

    pub fn machine(&self) -> &Machine<SkinPatient> {
        &self.m
    }

    /// Whether the checks after a search (or the placement) are running: the machine is idle.
    pub fn checking(&self) -> bool {
        self.checked.as_ref().is_some_and(|g| !matches!(g.phase, Phase::Search))
    }

    /// One input.
    pub async fn on<I: Io>(&mut self, io: &mut I, input: Input) {
        self.on_input(io, input).await;
        if self.checking() {
            self.drive_checks(io);
        }
    }

    async fn on_input<I: Io>(&mut self, io: &mut I, input: Input) {
        match input {
            Input::Pose(p) => self.on_pose(io, p),
            Input::Image(img) => self.on_image(io, img),
            Input::Decision(q) => {
                self.handle(io, Event::Decision { stamp: q.header.stamp.to_nanos(), action: q.action as usize })
            }
            Input::Recognition(r) => {
                let probabilities = r.probabilities.map(f64::from);
                self.handle(io, Event::Recognition { stamp: r.header.stamp.to_nanos(), probabilities });
            }
            Input::Status(s) => self.on_status(io, s),
            Input::Goal(g) => self.on_goal(io, g).await,
            Input::Cancel => {
                if self.goal_active && self.checking() {
                    self.end_checked(io, Outcome2::Canceled, "canceled".into());
                } else if self.goal_active {
                    self.handle(io, Event::Cancel);
                }
            }
            Input::Tick => {
                self.handle(io, Event::Tick);
                self.checks_tick(io);
            }
            Input::Heartbeat => self.heartbeat(io),
        }
    }

    /// The scan as markers: imaging plane at the probe, target, trail, candidates, truth, and
    /// now and then the skin.
    fn publish_markers<I: Io>(&mut self, io: &mut I) {
        self.beats += 1;
        let header = Header::new(Time::from_nanos(io.now()), self.cfg.world_frame.clone());
        let m = |id: i32, ns: &str, ty: i32, c: ColorRGBA, width: f64, points: Vec<Point>| Marker {
            header: header.clone(),
            ns: ns.into(),
            id,
            r#type: ty,
            action: Marker::ADD,
            pose: to_msg(&Pose::IDENTITY),
            scale: Vector3 { x: width, y: width, z: width },
            color: c,
            points,
            ..Default::default()
        };
        // Probe axis as a 20 mm arrow.
        let arrow = |p: &Pose| vec![point(p.translation), at(p, [0.0, 0.0, 0.02])];
        let mut out = vec![];
        if let Some(p) = self.m.pose() {
            use scan_model::image::{PIXEL_M, SIZE};
            let (w, d) = ((SIZE as f64 - 1.0) / 2.0 * PIXEL_M, (SIZE as f64 - 1.0) * PIXEL_M);
            let corners = [[0.0, -w, 0.0], [0.0, w, 0.0], [0.0, w, d], [0.0, -w, d], [0.0, -w, 0.0]];
            out.push(m(
                0,
                "imaging_plane",
                Marker::LINE_STRIP,
                color(0.2, 0.8, 1.0),
                0.001,
                corners.iter().map(|c| at(&p, *c)).collect(),
            ));
        }
        if self.m.state().is_active() {
            out.push(m(1, "target", Marker::ARROW, color(1.0, 0.6, 0.0), 0.003, arrow(&self.m.target())));
        }
        out.push(m(
            2,
            "trajectory",
            Marker::LINE_STRIP,
            color(0.6, 0.6, 0.6),
            0.001,
            self.trail.iter().map(|p| point(p.translation)).collect(),
        ));
        out.push(m(
            3,
            "candidates",
            Marker::SPHERE_LIST,
            color(0.0, 0.9, 0.3),
            0.004,
            self.m.candidates().iter().map(|p| point(p.translation)).collect(),
        ));
        for (k, t) in self.truth.iter().enumerate() {
            out.push(m(4 + k as i32, "ground_truth", Marker::ARROW, color(1.0, 0.1, 0.1), 0.003, arrow(t)));
        }
        if self.beats % 10 == 1 {
            out.push(m(10, "skin", Marker::POINTS, color(0.9, 0.75, 0.65), 0.002, self.skin.clone()));
        }
        io.send(Out::Markers(MarkerArray { markers: out }));
    }

    fn stamped(&self, now: Nanos, p: &Pose) -> PoseStamped {
        PoseStamped { header: Header::new(Time::from_nanos(now), self.cfg.world_frame.clone()), pose: to_msg(p) }
    }

    fn publish_status<I: Io>(&self, io: &mut I, state: u8, detail: String, stamp: Option<Time>) {
        self.publish_status_at(io, state, detail, stamp, self.m.pose().unwrap_or(self.m.target()), self.m.steps());
    }

    /// `step`: the machine's steps in this search (0 at a search's start: the policy node
    /// clears its frames on it), or at a goal's end all its steps.
    fn publish_status_at<I: Io>(
        &self,
        io: &mut I,
        state: u8,
        detail: String,
        stamp: Option<Time>,
        pose: Pose,
        step: u32,
    ) {
        let (d, t) = self.m.step_sizes();
        io.send(Out::Status(ScanStatus {
            header: Header::new(stamp.unwrap_or_else(|| Time::from_nanos(io.now())), self.cfg.world_frame.clone()),
            view: self.m.view().name().to_ascii_lowercase(),
            state,
            detail: format!("{ME}{detail}"),
            step,
            step_translation: d / 1000.0,
            step_rotation: t.to_radians(),
            candidates: self.m.candidates().len() as u32,
            probe_pose: to_msg(&pose),
        }));
    }

    fn heartbeat<I: Io>(&mut self, io: &mut I) {
        self.publish_markers(io);
        if let Some(g) = self.checked.as_ref().filter(|g| !matches!(g.phase, Phase::Search)) {
            let what = match &g.phase {
                Phase::Sweep(_, Job::Check) => "checking the search's end",
                Phase::Sweep(_, Job::Place) => "placing the probe",
                _ => "moving where the checks put the probe",
            };
            let detail = format!("{what}: {} sweep images", g.imaged);
            return self.publish_status(io, ScanStatus::STATE_WAITING_FOR_ARRIVAL, detail, None);
        }
        let s = self.m.state();
        let detail = if s == State::Holding { self.m.hold_reason().to_string() } else { format!("{s:?}") };
        self.publish_status(io, status_code(s), detail, None);
    }

    /// Feeds one event to the machine and carries out what it says.
    fn handle<I: Io>(&mut self, io: &mut I, event: Event) {
        let before = self.m.state();
        let now = io.now();
        let outs = self.m.handle(now, event);
        for o in outs {
            match o {
                Output::Target(p) => io.send(Out::Target(self.stamped(now, &p))),
                Output::Hold { reason } => {
                    tracing::warn!("holding: {reason}");
                    if let Some(p) = self.m.pose() {
                        io.send(Out::Target(self.stamped(now, &p)));
                    }
                    self.publish_status(io, ScanStatus::STATE_HOLDING, reason, None);
                }
                Output::Feedback { step, pose, candidates } => {
                    self.trail.push(pose);
                    self.publish_markers(io);
                    // Stamped with the decision image: the policy node commits that frame.
                    let stamp = Time::from_nanos(self.m.decision_image());
                    self.publish_status(io, ScanStatus::STATE_NAVIGATING, format!("step {step}"), Some(stamp));
                    if self.goal_active {
                        io.send(Out::Feedback(AcquireViewFeedback {
                            step,
                            pose: self.stamped(now, &pose),
                            candidates: candidates.iter().map(to_msg).collect(),
                        }));
                    }
                }
                Output::Finished(f) => {
                    let searched = matches!(f.outcome, Outcome2::Succeeded | Outcome2::NoCandidate);
                    if searched && self.goal_active && self.checked.is_some() {
                        self.after_search(io, now, f);
                    } else {
                        self.finished(io, now, f);
                    }
                }
                Output::Resumed { reason } => {
                    tracing::info!("resuming after: {reason}");
                    self.publish_status(io, ScanStatus::STATE_NAVIGATING, format!("resumed after: {reason}"), None);
                }
                // The agents answer every image; answers to the others are routine.
                Output::Dropped(why) if why.contains("waiting for") => tracing::debug!("dropped: {why}"),
                Output::Dropped(why) => tracing::warn!("dropped: {why}"),
            }
        }
        let after = self.m.state();
        if after != before {
            tracing::info!("{before:?} → {after:?}");
            self.heartbeat(io);
        }
    }

    fn finished<I: Io>(&mut self, io: &mut I, now: Nanos, mut f: Finish) {
        if f.outcome == Outcome2::Rejected {
            // Rejections are answered where the goal came in.
            return;
        }
        if let Some(g) = self.checked.take() {
            // A goal with checks: the steps of all its searches.
            f.steps += g.steps;
        }
        let (outcome, end, state) = match f.outcome {
            Outcome2::Succeeded => {
                (AcquireViewResult::OUTCOME_SUCCEEDED, GoalEnd::Succeeded, ScanStatus::STATE_SUCCEEDED)
            }
            Outcome2::NoCandidate => {
                (AcquireViewResult::OUTCOME_NO_CANDIDATE, GoalEnd::Aborted, ScanStatus::STATE_FAILED)
            }
            Outcome2::Canceled => (AcquireViewResult::OUTCOME_CANCELED, GoalEnd::Canceled, ScanStatus::STATE_IDLE),
            _ => (AcquireViewResult::OUTCOME_ABORTED, GoalEnd::Aborted, ScanStatus::STATE_FAILED),
        };
        tracing::info!("{}: {:?} after {} steps: {}", f.view.name(), f.outcome, f.steps, f.message);
        // The end status carries what the result does: the final pose, and as its stamp the
        // final image's, so a recording alone gives the result table back.
        let stamp = (f.image_stamp != 0).then(|| Time::from_nanos(f.image_stamp));
        self.publish_status_at(io, state, f.message.clone(), stamp, f.final_pose, f.steps);
        let result = AcquireViewResult {
            outcome,
            message: f.message,
            final_pose: self.stamped(now, &f.final_pose),
            image_stamp: Time::from_nanos(f.image_stamp),
            steps: f.steps,
        };
        if std::mem::take(&mut self.goal_active) {
            io.send(Out::Result(end, result));
        }
    }

    async fn on_goal<I: Io>(&mut self, io: &mut I, goal: AcquireViewGoal) {
        let Some(view) = StdView::from_index(goal.view as usize) else {
            tracing::warn!("goal rejected: view {} (0 PSL, 1 PSAP, 2 TSP)", goal.view);
            return io.reject_goal().await;
        };
        let outs = self.m.handle(io.now(), Event::Goal { view, max_steps: goal.max_steps });
        if let Some(Output::Finished(f)) = outs.iter().find(|o| matches!(o, Output::Finished(_))) {
            tracing::warn!("goal {} rejected: {}", view.name(), f.message);
            self.publish_status(io, status_code(self.m.state()), format!("goal rejected: {}", f.message), None);
            return io.reject_goal().await;
        }
        if !io.accept_goal().await {
            return self.handle(io, Event::Cancel);
        }
        self.goal_active = true;
        self.trail.clear();
        self.checked = self.cfg.checks.any().then(|| CheckedGoal {
            view,
            max_steps: goal.max_steps,
            searches: 0,
            steps: 0,
            outcome: Outcome2::Aborted,
            message: String::new(),
            image_stamp: 0,
            phase: Phase::Search,
            mv: None,
            imaged: 0,
            missed: 0,
        });
        tracing::info!("acquiring {} (max {} steps)", view.name(), goal.max_steps);
        self.publish_status(io, ScanStatus::STATE_NAVIGATING, format!("acquiring {}", view.name()), None);
    }

    fn on_image<I: Io>(&mut self, io: &mut I, img: Image) {
        let stamp = img.header.stamp.to_nanos();
        if let Err(e) = img.validate() {
            return tracing::warn!("dropped image stamped {stamp} ns: {e}");
        }
        if !matches!(img.encoding.as_str(), "mono8" | "8UC1") {
            return tracing::warn!("dropped image stamped {stamp} ns: encoding {} (mono8 expected)", img.encoding);
        }
        self.handle(io, Event::Image { stamp });
        self.checks_image(io, stamp, &img);
        let nz = scan_model::nonzero_fraction(&img.data);
        if nz < self.cfg.min_nonzero {
            let reason = format!("{:.0} % non-zero pixels (< {:.0} %)", nz * 100.0, self.cfg.min_nonzero * 100.0);
            self.handle(io, Event::CouplingLost { reason });
        }
    }

    fn on_pose<I: Io>(&mut self, io: &mut I, p: PoseStamped) {
        if !(p.header.frame_id.is_empty() || p.header.frame_id == self.cfg.world_frame) {
            return tracing::warn!(
                "dropped probe pose in frame {:?} (expected {})",
                p.header.frame_id,
                self.cfg.world_frame
            );
        }
        match from_msg(&p.pose) {
            Ok(pose) => {
                let stamp = p.header.stamp.to_nanos();
                self.handle(io, Event::Pose { stamp, pose });
                self.checks_pose(io, stamp, &pose);
            }
            Err(e) => tracing::warn!("dropped probe pose: {e}"),
        }
    }

    fn on_status<I: Io>(&mut self, io: &mut I, s: ScanStatus) {
        // Another node failed (a refused target, a safety hold). A robot that holds for a
        // stalled state reports HOLDING: the stall shows in this node's own inputs and is
        // waited out there.
        if s.state == ScanStatus::STATE_FAILED && !s.detail.starts_with(ME) {
            if self.checking() {
                return self.checks_refused(io, s.detail);
            }
            let unreachable = s.detail.contains(crate::UNREACHABLE);
            self.handle(io, Event::GuardRejected { reason: s.detail, unreachable });
        }
    }
}

/// The checks of a goal ([`NodeConfig::checks`]): after each search the chain runs on a
/// worker ([`crate::sweep`]) while the machine is idle, each sweep image a move of the probe.
impl CoordinatorNode {
    fn imaging() -> crate::checks::Imaging {
        (scan_model::image::SIZE, scan_model::image::SIZE, scan_model::image::PIXEL_M)
    }

    /// A search of a goal with checks ended (`f`, found or not): its end is checked, or the
    /// probe placed.
    fn after_search<I: Io>(&mut self, io: &mut I, now: Nanos, f: Finish) {
        let Some(g) = self.checked.as_mut() else { return };
        g.searches += 1;
        g.steps += f.steps;
        g.outcome = f.outcome;
        g.message = f.message;
        g.image_stamp = f.image_stamp;
        tracing::info!("{}: search {} ended after {} steps; checking", f.view.name(), g.searches, f.steps);
        let job = if self.cfg.checks.checks_search() { Job::Check } else { Job::Place };
        self.start_job(io, now, job, f.final_pose);
    }

    fn start_job<I: Io>(&mut self, io: &mut I, _now: Nanos, job: Job, end: Pose) {
        let kin = self.m.patient().kin.clone();
        let Some(g) = self.checked.as_mut() else { return };
        match Worker::spawn(job, g.view, end, kin, self.cfg.cranial, self.cfg.checks, Self::imaging()) {
            Ok(w) => g.phase = Phase::Sweep(w, job),
            Err(e) => return self.end_checked(io, Outcome2::Aborted, format!("cannot start the checks: {e}")),
        }
        self.heartbeat(io);
    }

    /// Starts a move to `to` (waypoints within the machine's move bound).
    fn start_move<I: Io>(&mut self, io: &mut I, to: Pose) {
        let now = io.now();
        let from = self.m.pose().unwrap_or(to);
        let (max_m, max_rad) = self.m.config().max_move();
        let mut hops: VecDeque<Pose> = route(&self.m.patient().kin, &from, &to, max_m, max_rad).into();
        let hop = hops.pop_front().expect("a route ends at its goal");
        io.send(Out::Target(self.stamped(now, &hop)));
        if let Some(g) = self.checked.as_mut() {
            g.mv = Some(Move { hops, hop, sent: now, arrived: None });
        }
    }

    /// What the worker wants next, or what comes after it.
    fn drive_checks<I: Io>(&mut self, io: &mut I) {
        loop {
            let Some(g) = self.checked.as_mut() else { return };
            if g.mv.is_some() {
                return;
            }
            let Phase::Sweep(w, job) = &mut g.phase else { return };
            let job = *job;
            match w.poll() {
                Polled::Busy => return,
                Polled::Request(p) => return self.start_move(io, p),
                Polled::Lost => return self.end_checked(io, Outcome2::Aborted, "the checks' worker failed".into()),
                Polled::Done(end) => {
                    (g.imaged, g.missed) = (g.imaged + w.imaged, g.missed + w.missed);
                    let now = io.now();
                    match (end, job) {
                        (JobEnd::Checked(c), _) if c.moved() && g.searches == 1 => {
                            let by = if c.by_levels { "the level count" } else { "the midline sweep" };
                            tracing::info!("{} moved the probe: searching again from there", by);
                            g.phase = Phase::Going { search: true };
                            self.start_move(io, c.pose);
                        }
                        (JobEnd::Checked(c), _) if self.cfg.checks.place.is_some() => {
                            self.start_job(io, now, Job::Place, c.pose);
                        }
                        (JobEnd::Checked(c), _) if c.moved() => {
                            g.phase = Phase::Going { search: false };
                            self.start_move(io, c.pose);
                        }
                        (JobEnd::Checked(c), _) => {
                            // Nothing moved the probe: the search's own end stands.
                            let (outcome, stamp) = (g.outcome, g.image_stamp);
                            let message = format!("{}; the checks left it there", g.message);
                            self.finish_checked(io, now, outcome, message, c.pose, stamp);
                        }
                        (JobEnd::Placed(p), _) => {
                            g.phase = Phase::Going { search: false };
                            self.start_move(io, p);
                        }
                    }
                    self.heartbeat(io);
                    if !self.checking() {
                        return;
                    }
                }
            }
        }
    }

    fn checks_pose<I: Io>(&mut self, io: &mut I, stamp: Nanos, pose: &Pose) {
        if !self.checking() {
            return;
        }
        let (tol_m, tol_rad) = (self.m.config().arrive_mm / 1000.0, self.m.config().arrive_deg.to_radians());
        let settle = (self.m.config().settle_s * 1e9) as Nanos;
        let Some(mv) = self.checked.as_mut().and_then(|g| g.mv.as_mut()) else { return };
        if mv.arrived.is_some() {
            return;
        }
        let (d, th) = pose.distance(&mv.hop);
        if d > tol_m || th > tol_rad {
            return;
        }
        match mv.hops.pop_front() {
            Some(next) => {
                mv.hop = next;
                mv.sent = io.now();
                io.send(Out::Target(self.stamped(io.now(), &next)));
            }
            None => mv.arrived = Some(stamp + settle),
        }
    }

    fn checks_image<I: Io>(&mut self, io: &mut I, stamp: Nanos, img: &Image) {
        if !self.checking() {
            return;
        }
        let Some(g) = self.checked.as_mut() else { return };
        let Some(arrived) = g.mv.as_ref().and_then(|m| m.arrived) else { return };
        if stamp < arrived {
            return;
        }
        g.mv = None;
        match &mut g.phase {
            Phase::Sweep(w, _) => w.answer(Some(img.data.clone())),
            Phase::Going { search: true } => {
                let now = io.now();
                let (view, max_steps) = (g.view, g.max_steps);
                g.phase = Phase::Search;
                let outs = self.m.handle(now, Event::Goal { view, max_steps });
                if let Some(Output::Finished(f)) = outs.iter().find(|o| matches!(o, Output::Finished(_))) {
                    let msg = format!("the second search could not start: {}", f.message);
                    return self.end_checked(io, Outcome2::Aborted, msg);
                }
                self.trail.clear();
                self.publish_status(io, ScanStatus::STATE_NAVIGATING, format!("searching {} again", view.name()), None);
            }
            Phase::Going { search: false } => {
                let (outcome, pose) = (g.outcome, self.m.pose().unwrap_or(self.m.target()));
                let message = format!("{}; placed after the checks ({} sweep images)", g.message, g.imaged);
                self.finish_checked(io, io.now(), outcome, message, pose, stamp);
            }
            Phase::Search => {}
        }
    }

    /// A sweep move the robot did not finish is answered with no image; any other move of the
    /// checks that fails ends the goal.
    fn move_failed<I: Io>(&mut self, io: &mut I, why: String) {
        let Some(g) = self.checked.as_mut() else { return };
        g.mv = None;
        match &mut g.phase {
            Phase::Sweep(w, _) => {
                tracing::debug!("sweep image left out: {why}");
                w.answer(None);
            }
            _ => self.end_checked(io, Outcome2::Aborted, why),
        }
    }

    fn checks_tick<I: Io>(&mut self, io: &mut I) {
        if !self.checking() {
            return;
        }
        let now = io.now();
        let timeout = (self.m.config().arrive_timeout_s * 1e9) as Nanos;
        let Some(mv) = self.checked.as_ref().and_then(|g| g.mv.as_ref()) else { return };
        // No arrival, or no image after it, within the arrival timeout.
        if now - mv.arrived.unwrap_or(mv.sent) > timeout {
            let what = if mv.arrived.is_some() { "no image came" } else { "the probe did not arrive" };
            self.move_failed(io, format!("{what} within {} s", self.m.config().arrive_timeout_s));
        }
    }

    fn checks_refused<I: Io>(&mut self, io: &mut I, reason: String) {
        if self.checked.as_ref().is_some_and(|g| g.mv.is_some()) {
            self.move_failed(io, format!("guard rejected a command: {reason}"));
        }
    }

    fn finish_checked<I: Io>(
        &mut self,
        io: &mut I,
        now: Nanos,
        outcome: Outcome2,
        message: String,
        final_pose: Pose,
        image_stamp: Nanos,
    ) {
        let view = self.m.view();
        self.finished(io, now, Finish { view, outcome, message, final_pose, image_stamp, steps: 0 });
        self.heartbeat(io);
    }

    /// Ends a goal while its checks run: the probe held where it is.
    fn end_checked<I: Io>(&mut self, io: &mut I, outcome: Outcome2, reason: String) {
        let now = io.now();
        let pose = self.m.pose().unwrap_or(self.m.target());
        io.send(Out::Target(self.stamped(now, &pose)));
        if outcome == Outcome2::Aborted {
            tracing::warn!("holding: {reason}");
        }
        self.finish_checked(io, now, outcome, reason, pose, 0);
    }
}

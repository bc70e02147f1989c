//! The coordinator node's logic without DDS: its inputs (`/probe/pose`, `/us/image`,
//! `/nav/q_values`, `/view/recognition`, `/scan/status`, the action's goals and cancels, the tick
//! and the heartbeat) go to the [`Machine`], and what it says goes out as messages —
//! `/probe/target_pose`, `/scan/status`, `/viz/markers`, the action's feedback and result.
//! `main.rs` wires an [`Io`] to the runtime; tests wire one to channels. Times in ns (ROS time).

use crate::patient::SkinPatient;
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
}

/// Runs the node until its input ends; a goal in progress is canceled then.
pub async fn run<I: Io>(io: &mut I, node: &mut CoordinatorNode) {
    while let Some(input) = io.recv().await {
        node.on(io, input).await;
    }
    if node.m.state().is_active() {
        node.handle(io, Event::Cancel);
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
        CoordinatorNode { cfg, m, skin, beats: 0, trail: vec![], truth, goal_active: false }
    }

    pub fn machine(&self) -> &Machine<SkinPatient> {
        &self.m
    }

    /// One input.
    pub async fn on<I: Io>(&mut self, io: &mut I, input: Input) {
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
                if self.goal_active {
                    self.handle(io, Event::Cancel);
                }
            }
            Input::Tick => self.handle(io, Event::Tick),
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
        self.publish_status_at(io, state, detail, stamp, self.m.pose().unwrap_or(self.m.target()));
    }

    fn publish_status_at<I: Io>(&self, io: &mut I, state: u8, detail: String, stamp: Option<Time>, pose: Pose) {
        let (d, t) = self.m.step_sizes();
        io.send(Out::Status(ScanStatus {
            header: Header::new(stamp.unwrap_or_else(|| Time::from_nanos(io.now())), self.cfg.world_frame.clone()),
            view: self.m.view().name().to_ascii_lowercase(),
            state,
            detail: format!("{ME}{detail}"),
            step: self.m.steps(),
            step_translation: d / 1000.0,
            step_rotation: t.to_radians(),
            candidates: self.m.candidates().len() as u32,
            probe_pose: to_msg(&pose),
        }));
    }

    fn heartbeat<I: Io>(&mut self, io: &mut I) {
        self.publish_markers(io);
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
                Output::Finished(f) => self.finished(io, now, f),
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

    fn finished<I: Io>(&mut self, io: &mut I, now: Nanos, f: Finish) {
        if f.outcome == Outcome2::Rejected {
            // Rejections are answered where the goal came in.
            return;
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
        self.publish_status_at(io, state, f.message.clone(), stamp, f.final_pose);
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
            Ok(pose) => self.handle(io, Event::Pose { stamp: p.header.stamp.to_nanos(), pose }),
            Err(e) => tracing::warn!("dropped probe pose: {e}"),
        }
    }

    fn on_status<I: Io>(&mut self, io: &mut I, s: ScanStatus) {
        // Another node failed (a refused target, a safety hold). A robot that holds for a
        // stalled state reports HOLDING: the stall shows in this node's own inputs and is
        // waited out there.
        if s.state == ScanStatus::STATE_FAILED && !s.detail.starts_with(ME) {
            self.handle(io, Event::GuardRejected { reason: s.detail });
        }
    }
}

//! The coordinator node: the dual-agent workflow (the pure [`coordinator::Machine`]) behind
//! the `/scan/acquire_view` action (sononav_msgs/AcquireView).
//!
//! In: `/probe/pose`, `/us/image` (only stamps and a coupling check), `/nav/q_values`,
//! `/view/recognition`, `/scan/status` (the robot guard's refusals). Out: `/probe/target_pose`,
//! `/scan/status` (on every change, on every step with the decision image's stamp — the policy
//! node advances its frame stack on it — and at `status_hz`), `/viz/markers`, the action's
//! feedback and result.
//! Parameters: the patient (`volume`, the file sim_probe images; required: the coordinator
//! follows its skin), `tick_hz`, `status_hz`, `min_nonzero`, topics, and `scan.*` (the core's
//! [`coordinator::Config`]: step limit, tolerances, timeouts, candidate threshold).

use anyhow::Context;
use coordinator::patient::SkinPatient;
use coordinator::{Event, Finish, Machine, Outcome2, Output, State};
use ros2_client::action::{ExecutingGoalHandle, GoalEndStatus};
use scan_model::msg::{from_msg, to_msg};
use scan_model::{Pose, ProbeKinematics, StdView};
use serde::{Deserialize, Serialize};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::geometry_msgs::{Point, Vector3};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{
    AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, NavigationQ, ScanStatus, ViewRecognition,
};
use sononav_msgs::std_msgs::{ColorRGBA, Header};
use sononav_msgs::visualization_msgs::{Marker, MarkerArray};
use sononav_runtime::action::{ActionServer, Msg};
use sononav_runtime::{Publisher, RosArgs, RosNode, Shutdown, qos};
use std::rc::Rc;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// The patient's volume (any format sim_probe reads; `sononav phantom --out DIR` writes
    /// one): the coordinator follows its skin. Required.
    volume: String,
    skin_threshold: f64,
    /// Timeouts are checked at this rate.
    tick_hz: f64,
    /// `/scan/status` heartbeat (besides every change).
    status_hz: f64,
    /// An image with fewer non-zero pixels than this fraction: probe coupling lost.
    min_nonzero: f64,
    world_frame: String,
    image_topic: String,
    pose_topic: String,
    target_topic: String,
    q_topic: String,
    recognition_topic: String,
    status_topic: String,
    action: String,
    /// `/viz/markers` (imaging plane, target, trajectory, candidates, ground-truth views).
    markers_topic: String,
    /// A phantom's views.yaml: its ground-truth views are drawn too (empty = none).
    views: String,
    scan: coordinator::Config,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            volume: String::new(),
            skin_threshold: sononav_volume::skin::DEFAULT_THRESHOLD,
            tick_hz: 50.0,
            status_hz: 2.0,
            min_nonzero: 0.3,
            world_frame: "lbr_link_0".into(),
            image_topic: "/us/image".into(),
            pose_topic: "/probe/pose".into(),
            target_topic: "/probe/target_pose".into(),
            q_topic: "/nav/q_values".into(),
            recognition_topic: "/view/recognition".into(),
            status_topic: "/scan/status".into(),
            action: "/scan/acquire_view".into(),
            markers_topic: "/viz/markers".into(),
            views: String::new(),
            scan: coordinator::Config::default(),
        }
    }
}

/// Status details of this node start with this; other publishers' holds are guard refusals.
const ME: &str = "coordinator: ";

type Server = ActionServer<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>;
type Goal = ExecutingGoalHandle<Msg<AcquireViewGoal>>;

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

struct Coordinator {
    node: RosNode,
    cfg: Config,
    m: Machine<SkinPatient>,
    server: Rc<Server>,
    goal: Option<Goal>,
    target: Publisher<PoseStamped>,
    status: Publisher<ScanStatus>,
    markers: Publisher<MarkerArray>,
    /// The patient's skin as points every 5 mm (sent with every 10th marker update).
    skin: Vec<Point>,
    beats: u64,
    /// Decision poses of the current goal.
    trail: Vec<Pose>,
    truth: Vec<Pose>,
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

impl Coordinator {
    /// The scan as markers: imaging plane at the probe, target, trail, candidates, truth, and
    /// now and then the skin.
    fn publish_markers(&mut self) {
        self.beats += 1;
        let header = Header::new(self.node.now(), self.cfg.world_frame.clone());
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
        if let Err(e) = self.markers.publish(MarkerArray { markers: out }) {
            tracing::warn!("{e}");
        }
    }

    fn stamped(&self, p: &Pose) -> PoseStamped {
        PoseStamped { header: Header::new(self.node.now(), self.cfg.world_frame.clone()), pose: to_msg(p) }
    }

    fn publish_status(&self, state: u8, detail: String, stamp: Option<Time>) {
        self.publish_status_at(state, detail, stamp, self.m.pose().unwrap_or(self.m.target()));
    }

    fn publish_status_at(&self, state: u8, detail: String, stamp: Option<Time>, pose: Pose) {
        let (d, t) = self.m.step_sizes();
        let msg = ScanStatus {
            header: Header::new(stamp.unwrap_or_else(|| self.node.now()), self.cfg.world_frame.clone()),
            view: self.m.view().name().to_ascii_lowercase(),
            state,
            detail: format!("{ME}{detail}"),
            step: self.m.steps(),
            step_translation: d / 1000.0,
            step_rotation: t.to_radians(),
            candidates: self.m.candidates().len() as u32,
            probe_pose: to_msg(&pose),
        };
        if let Err(e) = self.status.publish(msg) {
            tracing::warn!("{e}");
        }
    }

    fn heartbeat(&mut self) {
        self.publish_markers();
        let s = self.m.state();
        let detail = if s == State::Holding { self.m.hold_reason().to_string() } else { format!("{s:?}") };
        self.publish_status(status_code(s), detail, None);
    }

    /// Feeds one event to the machine and carries out what it says.
    fn handle(&mut self, event: Event) {
        let before = self.m.state();
        let outs = self.m.handle(self.node.now().to_nanos(), event);
        for o in outs {
            match o {
                Output::Target(p) => {
                    if let Err(e) = self.target.publish(self.stamped(&p)) {
                        tracing::warn!("{e}");
                    }
                }
                Output::Hold { reason } => {
                    tracing::warn!("holding: {reason}");
                    if let Some(p) = self.m.pose() {
                        let _ = self.target.publish(self.stamped(&p));
                    }
                    self.publish_status(ScanStatus::STATE_HOLDING, reason, None);
                }
                Output::Feedback { step, pose, candidates } => {
                    self.trail.push(pose);
                    self.publish_markers();
                    // Stamped with the decision image: the policy node commits that frame.
                    let stamp = Time::from_nanos(self.m.decision_image());
                    self.publish_status(ScanStatus::STATE_NAVIGATING, format!("step {step}"), Some(stamp));
                    if let Some(g) = self.goal.clone() {
                        let fb = AcquireViewFeedback {
                            step,
                            pose: self.stamped(&pose),
                            candidates: candidates.iter().map(to_msg).collect(),
                        };
                        let server = self.server.clone();
                        tokio::task::spawn_local(async move {
                            if let Err(e) = server.publish_feedback(g, Msg(fb)).await {
                                tracing::warn!("feedback: {e:?}");
                            }
                        });
                    }
                }
                Output::Finished(f) => self.finished(f),
                Output::Resumed { reason } => {
                    tracing::info!("resuming after: {reason}");
                    self.publish_status(ScanStatus::STATE_NAVIGATING, format!("resumed after: {reason}"), None);
                }
                // The agents answer every image; answers to the others are routine.
                Output::Dropped(why) if why.contains("waiting for") => tracing::debug!("dropped: {why}"),
                Output::Dropped(why) => tracing::warn!("dropped: {why}"),
            }
        }
        let after = self.m.state();
        if after != before {
            tracing::info!("{before:?} → {after:?}");
            self.heartbeat();
        }
    }

    fn finished(&mut self, f: Finish) {
        if f.outcome == Outcome2::Rejected {
            // Rejections are answered where the goal came in.
            return;
        }
        let (outcome, end, state) = match f.outcome {
            Outcome2::Succeeded => {
                (AcquireViewResult::OUTCOME_SUCCEEDED, GoalEndStatus::Succeeded, ScanStatus::STATE_SUCCEEDED)
            }
            Outcome2::NoCandidate => {
                (AcquireViewResult::OUTCOME_NO_CANDIDATE, GoalEndStatus::Aborted, ScanStatus::STATE_FAILED)
            }
            Outcome2::Canceled => {
                (AcquireViewResult::OUTCOME_CANCELED, GoalEndStatus::Canceled, ScanStatus::STATE_IDLE)
            }
            _ => (AcquireViewResult::OUTCOME_ABORTED, GoalEndStatus::Aborted, ScanStatus::STATE_FAILED),
        };
        tracing::info!("{}: {:?} after {} steps: {}", f.view.name(), f.outcome, f.steps, f.message);
        // The end status carries what the result does: the final pose, and as its stamp the
        // final image's, so a recording alone gives the result table back.
        let stamp = (f.image_stamp != 0).then(|| Time::from_nanos(f.image_stamp));
        self.publish_status_at(state, f.message.clone(), stamp, f.final_pose);
        let result = AcquireViewResult {
            outcome,
            message: f.message,
            final_pose: self.stamped(&f.final_pose),
            image_stamp: Time::from_nanos(f.image_stamp),
            steps: f.steps,
        };
        if let Some(g) = self.goal.take() {
            let server = self.server.clone();
            // The result goes out when the client asks for it; the loop does not wait.
            tokio::task::spawn_local(async move {
                if let Err(e) = server.send_result_response(g, end, Msg(result)).await {
                    tracing::warn!("result: {e:?}");
                }
            });
        }
    }

    async fn on_goal(&mut self, handle: ros2_client::action::NewGoalHandle<Msg<AcquireViewGoal>>) {
        let Some(Msg(goal)) = self.server.get_new_goal(handle.clone()) else { return };
        let Some(view) = StdView::from_index(goal.view as usize) else {
            tracing::warn!("goal rejected: view {} (0 PSL, 1 PSAP, 2 TSP)", goal.view);
            let _ = self.server.reject_goal(handle).await;
            return;
        };
        let outs = self.m.handle(self.node.now().to_nanos(), Event::Goal { view, max_steps: goal.max_steps });
        if let Some(Output::Finished(f)) = outs.iter().find(|o| matches!(o, Output::Finished(_))) {
            tracing::warn!("goal {} rejected: {}", view.name(), f.message);
            self.publish_status(status_code(self.m.state()), format!("goal rejected: {}", f.message), None);
            let _ = self.server.reject_goal(handle).await;
            return;
        }
        let accepted = match self.server.accept_goal(handle).await {
            Ok(a) => a,
            Err(e) => {
                tracing::warn!("accepting the goal: {e:?}");
                return self.handle(Event::Cancel);
            }
        };
        match self.server.start_executing_goal(accepted).await {
            Ok(g) => self.goal = Some(g),
            Err(e) => {
                tracing::warn!("executing the goal: {e:?}");
                return self.handle(Event::Cancel);
            }
        }
        self.trail.clear();
        tracing::info!("acquiring {} (max {} steps)", view.name(), goal.max_steps);
        self.publish_status(ScanStatus::STATE_NAVIGATING, format!("acquiring {}", view.name()), None);
    }

    async fn on_cancel(&mut self, c: ros2_client::action::CancelHandle) {
        let ours: Vec<_> = self.goal.iter().map(|g| g.goal_id()).filter(|id| c.contains_goal(id)).collect();
        if let Err(e) = self.server.respond_to_cancel_requests(&c, ours.clone().into_iter()).await {
            tracing::warn!("cancel response: {e:?}");
        }
        if !ours.is_empty() {
            self.handle(Event::Cancel);
        }
    }

    fn on_image(&mut self, img: Image) {
        let stamp = img.header.stamp.to_nanos();
        if let Err(e) = img.validate() {
            return tracing::warn!("dropped image stamped {stamp} ns: {e}");
        }
        if !matches!(img.encoding.as_str(), "mono8" | "8UC1") {
            return tracing::warn!("dropped image stamped {stamp} ns: encoding {} (mono8 expected)", img.encoding);
        }
        self.handle(Event::Image { stamp });
        let nz = scan_model::nonzero_fraction(&img.data);
        if nz < self.cfg.min_nonzero {
            self.handle(Event::CouplingLost {
                reason: format!("{:.0} % non-zero pixels (< {:.0} %)", nz * 100.0, self.cfg.min_nonzero * 100.0),
            });
        }
    }

    fn on_pose(&mut self, p: PoseStamped) {
        if !(p.header.frame_id.is_empty() || p.header.frame_id == self.cfg.world_frame) {
            return tracing::warn!(
                "dropped probe pose in frame {:?} (expected {})",
                p.header.frame_id,
                self.cfg.world_frame
            );
        }
        match from_msg(&p.pose) {
            Ok(pose) => self.handle(Event::Pose { stamp: p.header.stamp.to_nanos(), pose }),
            Err(e) => tracing::warn!("dropped probe pose: {e}"),
        }
    }

    fn on_status(&mut self, s: ScanStatus) {
        // Another node failed (a refused target, a safety hold). A robot that holds for a
        // stalled state reports HOLDING: the stall shows in this node's own inputs and is
        // waited out there.
        if s.state == ScanStatus::STATE_FAILED && !s.detail.starts_with(ME) {
            self.handle(Event::GuardRejected { reason: s.detail });
        }
    }
}

async fn run(mut node: RosNode, cfg: Config) -> anyhow::Result<()> {
    anyhow::ensure!(!cfg.volume.is_empty(), "parameter `volume` is required: the patient's volume file");
    let volume = sononav_volume::io::read_volume(std::path::Path::new(&cfg.volume))
        .with_context(|| format!("reading the patient {} (parameter `volume`)", cfg.volume))?;
    let skin_map = sononav_volume::skin::extract(&volume, cfg.skin_threshold, 0.002)
        .with_context(|| format!("the skin of {}", cfg.volume))?;
    let bounds = skin_map.bounds();
    let skin: Vec<Point> = {
        let (bx, by) = bounds;
        let n = |b: [f64; 2]| ((b[1] - b[0]) / 0.005) as usize + 1;
        (0..n(bx))
            .flat_map(|i| (0..n(by)).map(move |j| (bx[0] + i as f64 * 0.005, by[0] + j as f64 * 0.005)))
            .map(|(x, y)| point([x, y, skin_map.height(x, y)]))
            .collect()
    };
    let patient = SkinPatient::new(ProbeKinematics::new(skin_map), Some(cfg.scan.max_move()));
    let m = Machine::new(cfg.scan, patient).context("parameters scan.*")?;
    anyhow::ensure!(cfg.tick_hz > 0.0 && cfg.tick_hz <= 1000.0, "tick_hz {} must be in (0, 1000]", cfg.tick_hz);
    anyhow::ensure!(cfg.status_hz > 0.0 && cfg.status_hz <= 100.0, "status_hz {} must be in (0, 100]", cfg.status_hz);

    let poses = node.subscription::<PoseStamped>(&cfg.pose_topic, qos::reliable())?;
    let images = node.subscription::<Image>(&cfg.image_topic, qos::sensor_data())?;
    let qs = node.subscription::<NavigationQ>(&cfg.q_topic, qos::reliable())?;
    let recs = node.subscription::<ViewRecognition>(&cfg.recognition_topic, qos::reliable())?;
    let statuses = node.subscription::<ScanStatus>(&cfg.status_topic, qos::reliable())?;
    let target = node.publisher::<PoseStamped>(&cfg.target_topic, qos::reliable())?;
    let status = node.publisher::<ScanStatus>(&cfg.status_topic, qos::reliable())?;
    let markers = node.publisher::<MarkerArray>(&cfg.markers_topic, qos::reliable())?;
    let truth = if cfg.views.is_empty() {
        vec![]
    } else {
        let text = std::fs::read_to_string(&cfg.views)
            .with_context(|| format!("reading {} (parameter `views`)", cfg.views))?;
        let vf: scan_model::view::GroundTruth =
            serde_yaml::from_str(&text).with_context(|| format!("parsing {}", cfg.views))?;
        vf.views.values().map(|e| e.to_pose()).collect::<Result<Vec<_>, _>>().context("a view pose")?
    };
    let server = Rc::new(node.action_server::<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>(
        &cfg.action,
        "sononav_msgs",
        "AcquireView",
    )?);
    let mut shutdown = Shutdown::new()?;
    let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / cfg.tick_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut beat = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / cfg.status_hz));
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tracing::info!("action {} ready; targets on {}", cfg.action, target.topic());
    let mut c = Coordinator {
        node,
        cfg,
        m,
        server: server.clone(),
        goal: None,
        target,
        status,
        markers,
        skin,
        beats: 0,
        trail: vec![],
        truth,
    };
    loop {
        tokio::select! {
            p = poses.recv() => c.on_pose(p),
            img = images.recv() => c.on_image(img),
            q = qs.recv() => c.handle(Event::Decision { stamp: q.header.stamp.to_nanos(), action: q.action as usize }),
            r = recs.recv() => {
                let probabilities = r.probabilities.map(f64::from);
                c.handle(Event::Recognition { stamp: r.header.stamp.to_nanos(), probabilities });
            }
            s = statuses.recv() => c.on_status(s),
            _ = tick.tick() => c.handle(Event::Tick),
            _ = beat.tick() => c.heartbeat(),
            g = server.receive_new_goal() => match g {
                Ok(h) => c.on_goal(h).await,
                Err(e) => tracing::warn!("goal request: {e:?}"),
            },
            k = server.receive_cancel_request() => match k {
                Ok(h) => c.on_cancel(h).await,
                Err(e) => tracing::warn!("cancel request: {e:?}"),
            },
            _ = shutdown.recv() => break,
        }
    }
    if c.m.state().is_active() {
        c.handle(Event::Cancel);
    }
    Ok(())
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (node, cfg) = RosNode::start("coordinator", RosArgs::from_env()?, &Config::default())?;
    tokio::task::LocalSet::new().run_until(run(node, cfg)).await
}

//! The coordinator node: the dual-agent workflow (the pure [`coordinator::Machine`]) behind
//! the `/scan/acquire_view` action (sononav_msgs/AcquireView); its logic is
//! [`coordinator::node`], wired here to the runtime.
//!
//! In: `/probe/pose`, `/us/image` (only stamps and a coupling check), `/nav/q_values`,
//! `/view/recognition`, `/scan/status` (the robot guard's refusals). Out: `/probe/target_pose`,
//! `/scan/status` (on every change, on every step with the decision image's stamp — the policy
//! node advances its frame stack on it — and at `status_hz`), `/viz/markers`, the action's
//! feedback and result.
//! Parameters: the patient (`volume`, the file sim_probe images; required: the coordinator
//! follows its skin), `tick_hz`, `status_hz`, `min_nonzero`, topics, `checks` (the sweeps after
//! each search, beyond the paper; [`coordinator::checks`]), `cranial`, and `scan.*` (the core's
//! [`coordinator::Config`]: step limit, tolerances, timeouts, candidate threshold).

use anyhow::Context;
use coordinator::Machine;
use coordinator::node::{CoordinatorNode, GoalEnd, Input, Io, NodeConfig, Out, run};
use coordinator::patient::SkinPatient;
use scan_model::ProbeKinematics;
use serde::{Deserialize, Serialize};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{
    AcquireViewFeedback, AcquireViewGoal, AcquireViewResult, NavigationQ, ScanStatus, ViewRecognition,
};
use sononav_msgs::visualization_msgs::MarkerArray;
use sononav_runtime::action::{self, GoalServer, ServerEvent};
use sononav_runtime::{Inputs, Publisher, RosArgs, RosNode, qos};
use std::time::Duration;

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
    /// The checks after each search, beyond the paper: `lc`, `ml`, `fp` joined by `+`, as in
    /// `sononav evaluate --method rl+asr+dl+lc+ml+fp` (empty = none, the paper's workflow).
    /// Their plans are calibrated on the v2 patients. Each sweep image is a robot move.
    checks: String,
    /// The patient's cranial direction in `world_frame` (x, y): the sweeps' axis. The
    /// simulated patients lie along +y.
    cranial: [f64; 2],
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
            checks: String::new(),
            cranial: [0.0, 1.0],
            scan: coordinator::Config::default(),
        }
    }
}

type Server = GoalServer<AcquireViewGoal, AcquireViewResult, AcquireViewFeedback>;

struct DdsIo {
    node: RosNode,
    inputs: Inputs<Input>,
    server: Server,
    target: Publisher<PoseStamped>,
    status: Publisher<ScanStatus>,
    markers: Publisher<MarkerArray>,
}

impl Io for DdsIo {
    async fn recv(&mut self) -> Option<Input> {
        loop {
            let e = tokio::select! {
                i = self.inputs.recv() => return i,
                e = self.server.next() => e,
            };
            match e {
                ServerEvent::Goal(g) => return Some(Input::Goal(g)),
                // Answered outside the select: the answer must not be dropped half-sent.
                ServerEvent::CancelRequest => {
                    if self.server.answer_cancel().await {
                        return Some(Input::Cancel);
                    }
                }
            }
        }
    }
    fn now(&self) -> i64 {
        self.node.now().to_nanos()
    }
    fn send(&mut self, out: Out) {
        match out {
            Out::Target(p) => self.target.send(p),
            Out::Status(s) => self.status.send(s),
            Out::Markers(m) => self.markers.send(m),
            Out::Feedback(f) => self.server.feedback(f),
            Out::Result(end, r) => {
                let end = match end {
                    GoalEnd::Succeeded => action::GoalEnd::Succeeded,
                    GoalEnd::Aborted => action::GoalEnd::Aborted,
                    GoalEnd::Canceled => action::GoalEnd::Canceled,
                };
                self.server.finish(end, r);
            }
        }
    }
    async fn accept_goal(&mut self) -> bool {
        self.server.accept().await.inspect_err(|e| tracing::warn!("{e}")).is_ok()
    }
    async fn reject_goal(&mut self) {
        self.server.reject().await;
    }
}

/// The patient's skin from its volume, and the ground-truth views of `views` (if named).
fn load_patient(cfg: &Config) -> anyhow::Result<(ProbeKinematics, Vec<scan_model::Pose>)> {
    anyhow::ensure!(!cfg.volume.is_empty(), "parameter `volume` is required: the patient's volume file");
    let volume = sononav_volume::io::read_volume(std::path::Path::new(&cfg.volume))
        .with_context(|| format!("reading the patient {} (parameter `volume`)", cfg.volume))?;
    let skin = sononav_volume::skin::extract(&volume, cfg.skin_threshold, 0.002)
        .with_context(|| format!("the skin of {}", cfg.volume))?;
    let truth = if cfg.views.is_empty() {
        vec![]
    } else {
        let text = std::fs::read_to_string(&cfg.views)
            .with_context(|| format!("reading {} (parameter `views`)", cfg.views))?;
        let vf: scan_model::view::GroundTruth =
            serde_yaml::from_str(&text).with_context(|| format!("parsing {}", cfg.views))?;
        vf.views.values().map(|e| e.to_pose()).collect::<Result<Vec<_>, _>>().context("a view pose")?
    };
    Ok((ProbeKinematics::new(skin), truth))
}

async fn start(mut node: RosNode, cfg: Config) -> anyhow::Result<()> {
    let (kin, truth) = load_patient(&cfg)?;
    let patient = SkinPatient::new(kin, Some(cfg.scan.max_move()));
    let m = Machine::new(cfg.scan, patient).context("parameters scan.*")?;
    anyhow::ensure!(cfg.tick_hz > 0.0 && cfg.tick_hz <= 1000.0, "tick_hz {} must be in (0, 1000]", cfg.tick_hz);
    anyhow::ensure!(cfg.status_hz > 0.0 && cfg.status_hz <= 100.0, "status_hz {} must be in (0, 100]", cfg.status_hz);
    let inputs = Inputs::new()?
        .topic(node.subscription::<PoseStamped>(&cfg.pose_topic, qos::reliable())?, Input::Pose)
        .topic(node.subscription::<Image>(&cfg.image_topic, qos::sensor_data())?, Input::Image)
        .topic(node.subscription::<NavigationQ>(&cfg.q_topic, qos::reliable())?, Input::Decision)
        .topic(node.subscription::<ViewRecognition>(&cfg.recognition_topic, qos::reliable())?, Input::Recognition)
        .topic(node.subscription::<ScanStatus>(&cfg.status_topic, qos::reliable())?, Input::Status)
        .every(Duration::from_secs_f64(1.0 / cfg.tick_hz), || Input::Tick)
        .every(Duration::from_secs_f64(1.0 / cfg.status_hz), || Input::Heartbeat);
    let target = node.publisher::<PoseStamped>(&cfg.target_topic, qos::reliable())?;
    let status = node.publisher::<ScanStatus>(&cfg.status_topic, qos::reliable())?;
    let markers = node.publisher::<MarkerArray>(&cfg.markers_topic, qos::reliable())?;
    let server = node.action_server(&cfg.action, "sononav_msgs/action/AcquireView")?;
    tracing::info!("action {} ready; targets on {}", cfg.action, target.topic());
    let checks = coordinator::checks::Checks::parse(&cfg.checks).context("parameter `checks`")?;
    let [cx, cy] = cfg.cranial;
    anyhow::ensure!(
        cx.is_finite() && cy.is_finite() && cx.hypot(cy) > 1e-6,
        "cranial {:?} must be a direction",
        cfg.cranial
    );
    if checks.any() {
        tracing::info!("checks after each search: {}", cfg.checks);
    }
    let node_cfg =
        NodeConfig { world_frame: cfg.world_frame.clone(), min_nonzero: cfg.min_nonzero, checks, cranial: cfg.cranial };
    let mut core = CoordinatorNode::new(node_cfg, m, truth);
    let mut io = DdsIo { node, inputs, server, target, status, markers };
    run(&mut io, &mut core).await;
    Ok(())
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (node, cfg) = RosNode::start("coordinator", RosArgs::from_env()?, &Config::default())?;
    tokio::task::LocalSet::new().run_until(start(node, cfg)).await
}

//! The rl_policy node: `/us/image` (mono8 150×150) → `/nav/q_values` (10 Q-values, the
//! chosen action, the image stamp). `/scan/status` from the coordinator picks the view's policy
//! and names each step's decision image, which enters the frame stack. Parameters: policy
//! (stem with `{view}`; default the shipped v2 policies with the shadow reward), views, view,
//! topics, stack_every_image, threads; for policies made with `--heading`, pose_topic and
//! patient_heading_deg (the probe's heading from /probe/pose is an input of theirs).

use anyhow::Context;
use rl_policy::dqn::Policy;
use rl_policy::node::PolicyNode;
use scan_model::StdView;
use serde::{Deserialize, Serialize};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{NavigationQ, ScanStatus};
use sononav_runtime::{Inputs, RosArgs, RosNode, qos};
use std::collections::HashMap;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// Policy stem (`.yaml` + `.safetensors`); `{view}` is replaced by psl, psap or tsp.
    /// Empty = the shipped models/rl_policy/v2/{view}_asr.
    policy: String,
    /// The views to load a policy for; the coordinator's status picks the active one.
    views: Vec<String>,
    /// The active view until the coordinator names one.
    view: String,
    image_topic: String,
    q_topic: String,
    status_topic: String,
    /// The probe's pose (`world_from_probe`), read by policies made with `--heading`.
    pose_topic: String,
    /// The patient's heading in the robot's base frame (°, about +z; 0: the spine along the
    /// simulation's), taken off the probe's heading for `--heading` policies.
    patient_heading_deg: f64,
    /// Stack every image (a plain image stream, no coordinator) instead of the coordinator's
    /// decision images.
    stack_every_image: bool,
    threads: i64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            policy: String::new(),
            views: vec!["psl".into(), "psap".into(), "tsp".into()],
            view: "psl".into(),
            image_topic: "/us/image".into(),
            q_topic: "/nav/q_values".into(),
            status_topic: "/scan/status".into(),
            pose_topic: "/probe/pose".into(),
            patient_heading_deg: 0.0,
            stack_every_image: false,
            threads: 1,
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("rl_policy", RosArgs::from_env()?, &Config::default())?;
    tch::set_num_threads(i32::try_from(cfg.threads).ok().filter(|t| *t >= 1).context("threads must be ≥ 1")?);
    let mut active: StdView = cfg.view.parse()?;
    let mut views: Vec<StdView> = cfg.views.iter().map(|v| v.parse()).collect::<Result<_, _>>()?;
    if !views.contains(&active) {
        views.push(active);
    }
    let mut policies: HashMap<StdView, Policy> = HashMap::new();
    for v in &views {
        let name = v.name().to_ascii_lowercase();
        let stem: std::path::PathBuf = if cfg.policy.is_empty() {
            rl_policy::dqn::shipped(*v, true)
        } else {
            cfg.policy.replace("{view}", &name).into()
        };
        let p = Policy::load(&stem, tch::Device::cuda_if_available())
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("loading the {name} policy {} (parameter `policy`)", stem.display()))?;
        tracing::info!("{name}: {}", stem.display());
        policies.insert(*v, p);
    }
    let size = policies[&active].meta.net.input;
    anyhow::ensure!(
        policies.values().all(|p| p.meta.net.input == size),
        "the policies of {:?} have different input sizes; load policies of one preset",
        cfg.views
    );
    let heading = policies[&active].meta.net.heading;
    anyhow::ensure!(
        policies.values().all(|p| p.meta.net.heading == heading),
        "some policies of {:?} read the probe's heading and some do not; load policies of one kind",
        cfg.views
    );
    let mut core = PolicyNode::new(size, cfg.stack_every_image)
        .with_prev_actions(policies.values().map(|p| p.meta.net.prev_inputs()).max().unwrap_or(0));
    let mut inputs = Inputs::new()?
        .topic(node.subscription::<Image>(&cfg.image_topic, qos::sensor_data())?, In::Image)
        .topic(node.subscription::<ScanStatus>(&cfg.status_topic, qos::reliable())?, In::Status);
    if heading {
        anyhow::ensure!(cfg.patient_heading_deg.is_finite(), "patient_heading_deg must be finite");
        core = core.with_heading(cfg.patient_heading_deg.to_radians());
        inputs = inputs.topic(node.subscription::<PoseStamped>(&cfg.pose_topic, qos::reliable())?, In::Pose);
    }
    let out = node.publisher::<NavigationQ>(&cfg.q_topic, qos::reliable())?;
    tracing::info!("{} → {}, active view {}", cfg.image_topic, out.topic(), active.name());
    while let Some(input) = inputs.recv().await {
        match input {
            In::Image(img) => {
                let policy = &policies[&active];
                match core.process(&img, &mut |obs: &[u8]| policy.act(obs).1) {
                    Ok(q) => out.send(q),
                    Err(e) => tracing::warn!("dropped image stamped {} ns: {e}", img.header.stamp.to_nanos()),
                }
            }
            In::Pose(p) => match scan_model::msg::from_msg(&p.pose) {
                Ok(pose) => core.set_pose(pose),
                Err(e) => tracing::warn!("dropped probe pose: {e}"),
            },
            In::Status(s) => {
                if let Ok(v) = s.view.parse::<StdView>()
                    && v != active
                {
                    if policies.contains_key(&v) {
                        tracing::info!("active view {}", v.name());
                        active = v;
                        core.clear();
                    } else {
                        tracing::warn!(
                            "the coordinator acquires {}, but no policy for it is loaded (parameter `views`)",
                            v.name()
                        );
                    }
                }
                if s.state == ScanStatus::STATE_NAVIGATING {
                    if s.step == 0 {
                        core.clear();
                    } else {
                        // Heartbeats carry the current time, not an image's stamp: no match.
                        core.commit(s.header.stamp.to_nanos());
                    }
                }
            }
        }
    }
    Ok(())
}

/// The node's inputs.
enum In {
    Image(Image),
    Pose(PoseStamped),
    Status(ScanStatus),
}

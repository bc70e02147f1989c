//! The rl_policy node: `/us/image` (mono8 150×150) → `/nav/q_values` (10 Q-values, the
//! chosen action, the image stamp). Parameters: policy (stem; default the shipped cpu policy
//! for `view` with the shadow reward), view, topics, threads.

use anyhow::Context;
use rl_policy::dqn::Policy;
use rl_policy::node::PolicyNode;
use serde::{Deserialize, Serialize};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::NavigationQ;
use sononav_runtime::{RosArgs, RosNode, Shutdown, qos};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// Policy stem (`.yaml` + `.safetensors`); empty = models/rl_policy/<view>_asr.
    policy: String,
    /// psl, psap or tsp.
    view: String,
    image_topic: String,
    q_topic: String,
    threads: i64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            policy: String::new(),
            view: "psl".into(),
            image_topic: "/us/image".into(),
            q_topic: "/nav/q_values".into(),
            threads: 1,
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("rl_policy", RosArgs::from_env()?, &Config::default())?;
    tch::set_num_threads(i32::try_from(cfg.threads).ok().filter(|t| *t >= 1).context("threads must be ≥ 1")?);
    let view = match cfg.view.to_ascii_lowercase().as_str() {
        "psl" => sim_probe::StdView::Psl,
        "psap" => sim_probe::StdView::Psap,
        "tsp" => sim_probe::StdView::Tsp,
        v => anyhow::bail!("view {v:?}: psl, psap or tsp"),
    };
    let stem = if cfg.policy.is_empty() {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../../models/rl_policy/{}_asr", view.name().to_ascii_lowercase()))
    } else {
        cfg.policy.clone().into()
    };
    let policy = Policy::load(&stem, tch::Device::cuda_if_available())
        .map_err(anyhow::Error::msg)
        .context("loading the policy (parameter `policy`)")?;
    let mut core = PolicyNode::new(policy.meta.net.input, |obs: &[u8]| policy.act(obs).1);
    let images = node.subscription::<Image>(&cfg.image_topic, qos::sensor_data())?;
    let out = node.publisher::<NavigationQ>(&cfg.q_topic, qos::reliable())?;
    let mut shutdown = Shutdown::new()?;
    tracing::info!("{} → {} with {}", images.topic(), out.topic(), stem.display());
    loop {
        let img = tokio::select! {
            img = images.recv() => img,
            _ = shutdown.recv() => break,
        };
        match core.process(&img) {
            Ok(q) => {
                if let Err(e) = out.publish(q) {
                    tracing::warn!("{e}");
                }
            }
            Err(e) => tracing::warn!("dropped image stamped {} ns: {e}", img.header.stamp.to_nanos()),
        }
    }
    Ok(())
}

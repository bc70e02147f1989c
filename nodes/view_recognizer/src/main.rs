//! The view_recognizer node: `/us/image` (mono8 150×150) → `/view/recognition` (PSL, PSAP,
//! TSP, background probabilities + the image stamp). Parameters: weights (model stem, default
//! the shipped v2 weights without MSF, `v2_cpu_nomsf`), topics, image_size, threads.

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sononav_msgs::node::run_map;
use sononav_msgs::sononav_msgs::ViewRecognition;
use sononav_runtime::{Inputs, MapNode, RosArgs, RosNode, qos};
use view_recognizer::model::Net;
use view_recognizer::node::Recognizer;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// Model stem: `<weights>.yaml` + `<weights>.safetensors`; empty = the shipped weights.
    weights: String,
    image_topic: String,
    recognition_topic: String,
    /// Accepted image size (square).
    image_size: i64,
    /// libtorch intra-op threads.
    threads: i64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            weights: String::new(),
            image_topic: "/us/image".into(),
            recognition_topic: "/view/recognition".into(),
            image_size: 150,
            threads: 1,
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("view_recognizer", RosArgs::from_env()?, &Config::default())?;
    let threads = i32::try_from(cfg.threads).ok().filter(|t| *t >= 1).context("threads must be ≥ 1")?;
    let size = usize::try_from(cfg.image_size).ok().filter(|s| *s >= 11).context("image_size must be ≥ 11")?;
    tch::set_num_threads(threads);
    let stem = if cfg.weights.is_empty() {
        view_recognizer::train::shipped(view_recognizer::train::DEFAULT_WEIGHTS)
    } else {
        cfg.weights.clone().into()
    };
    let net = Net::load(&stem, tch::Device::cuda_if_available())
        .context("loading the recognizer weights (parameter `weights`)")?;
    let mut rec = Recognizer::new(net, size);
    let out = node.publisher::<ViewRecognition>(&cfg.recognition_topic, qos::reliable())?;
    tracing::info!("{} → {} with {}", cfg.image_topic, out.topic(), stem.display());
    let inputs = Inputs::new()?.topic(node.subscription(&cfg.image_topic, qos::sensor_data())?, |i| i);
    run_map(&mut MapNode { inputs, out }, |img| rec.process(img)).await;
    Ok(())
}

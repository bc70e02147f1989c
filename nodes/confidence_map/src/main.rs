//! The confidence_map node: `/us/image` → `/us/confidence` (32FC1, same stamp) and
//! `/us/confidence_roi` (8 ROI means). Parameters: alpha, beta, gamma, topics.

use anyhow::Context;
use confidence_map::Params;
use confidence_map::node::ConfidenceNode;
use serde::{Deserialize, Serialize};
use sononav_msgs::node::run_map;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::RoiConfidence;
use sononav_runtime::{Inputs, MapNode, RosArgs, RosNode, qos};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    /// alpha, beta, gamma (the core's own configuration, as top-level parameters).
    #[serde(flatten)]
    params: Params,
    /// 1 = exact map; k > 1 = reduced-accuracy mode (exact map of the k× downsampled image).
    downsample: i64,
    image_topic: String,
    confidence_topic: String,
    roi_topic: String,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            params: Params::default(),
            downsample: 1,
            image_topic: "/us/image".into(),
            confidence_topic: "/us/confidence".into(),
            roi_topic: "/us/confidence_roi".into(),
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("confidence_map", RosArgs::from_env()?, &Config::default())?;
    let params = cfg.params;
    let downsample = usize::try_from(cfg.downsample).context("downsample must be ≥ 1")?;
    let mut core = ConfidenceNode::with_downsample(params, downsample).context("invalid confidence parameters")?;
    let confidence = node.publisher::<Image>(&cfg.confidence_topic, qos::sensor_data())?;
    let roi = node.publisher::<RoiConfidence>(&cfg.roi_topic, qos::sensor_data())?;
    tracing::info!("{} → {} and {}", cfg.image_topic, confidence.topic(), roi.topic());
    let inputs = Inputs::new()?.topic(node.subscription(&cfg.image_topic, qos::sensor_data())?, |i| i);
    let mut io = MapNode { inputs, out: (confidence, roi) };
    run_map(&mut io, |img| core.process(img).map(|o| o.messages())).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_are_the_core_params_at_top_level() {
        let args =
            RosArgs::parse(["--ros-args", "-p", "gamma:=0.03", "-p", "beta:=100", "-p", "downsample:=2"]).unwrap();
        let r = sononav_runtime::params::resolve("/confidence_map", &args, &Config::default()).unwrap();
        assert_eq!(r.config.params, Params { alpha: 2.0, beta: 100.0, gamma: 0.03 });
        assert_eq!(r.config.downsample, 2);
        assert!(r.values.contains_key("alpha") && r.values.contains_key("image_topic"));
        let bad = RosArgs::parse(["--ros-args", "-p", "params.alpha:=1.0"]).unwrap();
        assert!(sononav_runtime::params::resolve("/confidence_map", &bad, &Config::default()).is_err());
    }
}

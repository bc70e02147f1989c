//! The confidence_map node: `/us/image` → `/us/confidence` (32FC1, same stamp) and
//! `/us/confidence_roi` (8 ROI means). Parameters: alpha, beta, gamma, topics.

use anyhow::Context;
use confidence_map::Params;
use confidence_map::node::{ConfidenceNode, DropReason, Io, Output, run};
use serde::{Deserialize, Serialize};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::RoiConfidence;
use sononav_runtime::{Inputs, Publisher, RosArgs, RosNode, qos};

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

struct DdsIo {
    images: Inputs<Image>,
    confidence: Publisher<Image>,
    roi: Publisher<RoiConfidence>,
}

impl Io for DdsIo {
    async fn recv(&mut self) -> Option<Image> {
        self.images.recv().await
    }

    fn publish(&mut self, out: Output) {
        self.confidence.send(out.confidence);
        self.roi.send(out.roi);
    }

    fn dropped(&mut self, stamp_ns: i64, reason: &DropReason) {
        tracing::warn!("dropped image stamped {stamp_ns} ns: {reason}");
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("confidence_map", RosArgs::from_env()?, &Config::default())?;
    let params = cfg.params;
    let downsample = usize::try_from(cfg.downsample).context("downsample must be ≥ 1")?;
    let mut core = ConfidenceNode::with_downsample(params, downsample).context("invalid confidence parameters")?;
    let mut io = DdsIo {
        images: Inputs::new()?.topic(node.subscription(&cfg.image_topic, qos::sensor_data())?, |i| i),
        confidence: node.publisher(&cfg.confidence_topic, qos::sensor_data())?,
        roi: node.publisher(&cfg.roi_topic, qos::sensor_data())?,
    };
    tracing::info!("{} → {} and {}", cfg.image_topic, io.confidence.topic(), io.roi.topic());
    run(&mut io, &mut core).await;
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

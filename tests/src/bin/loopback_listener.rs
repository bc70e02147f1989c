//! Receives `count` test images on `topic` (reliable), checks every byte, and prints
//! `recv <seq> <stamp_ns> <checksum>` per frame. Exits non-zero on a bad or missing frame.

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use sononav_integration_tests::{checksum, verify_image};
use sononav_msgs::sensor_msgs::Image;
use sononav_runtime::{RosArgs, RosNode, qos};
use std::time::Duration;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    topic: String,
    count: i64,
    timeout_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config { topic: "/test/image".into(), count: 150, timeout_s: 60.0 }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let args = RosArgs::from_env()?;
    let (mut node, cfg) = RosNode::start("loopback_listener", args, &Config::default())?;
    let sub = node.subscription::<Image>(&cfg.topic, qos::reliable_depth(cfg.count.max(1) as usize))?;
    println!("ready {}", sub.topic());
    let receive = async {
        let mut next = 0u32;
        while (next as i64) < cfg.count {
            let img = sub.recv().await;
            let seq = verify_image(&img).map_err(anyhow::Error::msg)?;
            println!("recv {seq} {} {}", img.header.stamp.to_nanos(), checksum(&img.data));
            if seq != next {
                bail!("frame {seq} arrived when {next} was due (lost or reordered)");
            }
            next += 1;
        }
        anyhow::Ok(())
    };
    tokio::select! {
        r = tokio::time::timeout(Duration::from_secs_f64(cfg.timeout_s), receive) => {
            r.context("timed out waiting for images")?
        }
        _ = sononav_runtime::shutdown_signal() => bail!("interrupted"),
    }
}

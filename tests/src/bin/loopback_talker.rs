//! Publishes `count` test images at `rate_hz` on `topic` (reliable), printing
//! `sent <seq> <stamp_ns> <checksum>` per frame.

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use sononav_integration_tests::{checksum, test_image};
use sononav_runtime::{RosArgs, RosNode, qos};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    topic: String,
    rate_hz: f64,
    count: i64,
    width: i64,
    height: i64,
    /// How long to wait for a subscriber before giving up [s].
    match_timeout_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            topic: "/test/image".into(),
            rate_hz: 30.0,
            count: 150,
            width: 150,
            height: 150,
            match_timeout_s: 30.0,
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let args = RosArgs::from_env()?;
    let (mut node, cfg) = RosNode::start("loopback_talker", args, &Config::default())?;
    if cfg.rate_hz <= 0.0 || cfg.count < 0 || cfg.width <= 0 || cfg.height <= 0 {
        bail!("invalid configuration {cfg:?}");
    }
    let publisher = node
        .publisher(&cfg.topic, qos::reliable_depth(cfg.count.max(1) as usize))
        .context("creating the image publisher")?;
    let deadline = Instant::now() + Duration::from_secs_f64(cfg.match_timeout_s);
    while publisher.subscription_count(&node) == 0 {
        if Instant::now() > deadline {
            bail!("no subscriber on {} after {} s", publisher.topic(), cfg.match_timeout_s);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Let the reader's side of discovery settle before the first sample.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    for seq in 0..cfg.count as u32 {
        tick.tick().await;
        let img = test_image(seq, cfg.width as u32, cfg.height as u32, node.now());
        println!("sent {seq} {} {}", img.header.stamp.to_nanos(), checksum(&img.data));
        publisher.publish_async(img).await.with_context(|| format!("publishing frame {seq}"))?;
    }
    // Reliable delivery: give retransmissions time before the writer disappears.
    tokio::time::sleep(Duration::from_secs(2)).await;
    Ok(())
}

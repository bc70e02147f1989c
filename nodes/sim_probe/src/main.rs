//! The sim_probe node (pose mode): publishes `/us/image_raw` and `/probe/pose` at `rate_hz`,
//! moves the probe on `/probe/target_pose`. Parameters: volume (empty = the default phantom),
//! mode, rate_hz, initial_pose ([x, y, z, qx, qy, qz, qw], empty = over the patient's middle),
//! skin_threshold, topics, frames.

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use sim_probe::node::{Event, Io, Output, SimProbe, TargetError, run};
use sim_probe::phantom::{Phantom, PhantomSpec};
use sim_probe::{ImagingParams, Pose, ProbeKinematics, Quat, SkinMap, Slicer};
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_runtime::{Publisher, RosArgs, RosNode, Shutdown, Subscription, qos};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    volume: String,
    mode: String,
    rate_hz: f64,
    initial_pose: Vec<f64>,
    skin_threshold: f64,
    phantom_seed: i64,
    phantom_subject: i64,
    image_topic: String,
    pose_topic: String,
    target_topic: String,
    world_frame: String,
    probe_frame: String,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            volume: String::new(),
            mode: "pose".into(),
            rate_hz: 30.0,
            initial_pose: vec![],
            skin_threshold: sim_probe::phantom::SKIN_THRESHOLD,
            phantom_seed: 0,
            phantom_subject: 0,
            image_topic: "/us/image_raw".into(),
            pose_topic: "/probe/pose".into(),
            target_topic: "/probe/target_pose".into(),
            world_frame: "lbr_link_0".into(),
            probe_frame: "probe".into(),
        }
    }
}

fn build(cfg: &Config) -> anyhow::Result<SimProbe> {
    if cfg.mode != "pose" {
        bail!("mode {:?} is not available yet (only \"pose\"; robot mode comes with impedance_command)", cfg.mode);
    }
    if !(cfg.rate_hz > 0.0 && cfg.rate_hz <= 1000.0) {
        bail!("rate_hz {} must be in (0, 1000]", cfg.rate_hz);
    }
    let (volume, skin, default_pose) = if cfg.volume.is_empty() {
        let spec =
            PhantomSpec { seed: cfg.phantom_seed as u64, subject: cfg.phantom_subject as u32, ..Default::default() };
        tracing::info!("generating the default phantom (seed {}, subject {})", spec.seed, spec.subject);
        let ph = Phantom::generate(&spec).map_err(anyhow::Error::msg)?;
        let start = ph.view(sim_probe::StdView::Psl);
        (ph.volume, ph.skin, Some(start))
    } else {
        let v = sim_probe::io::read_volume(std::path::Path::new(&cfg.volume))?;
        let skin =
            SkinMap::extract(&v, cfg.skin_threshold, 0.002).with_context(|| format!("skin of {}", cfg.volume))?;
        (v, skin, None)
    };
    let initial = match cfg.initial_pose.as_slice() {
        [] => default_pose,
        [x, y, z, qx, qy, qz, qw] => Some(
            Pose::from_position_quat([*x, *y, *z], Quat { w: *qw, x: *qx, y: *qy, z: *qz }).context("initial_pose")?,
        ),
        other => bail!("initial_pose needs 7 numbers [x, y, z, qx, qy, qz, qw], got {}", other.len()),
    };
    let slicer = Slicer::new(&volume);
    Ok(SimProbe::new(slicer, ProbeKinematics::new(skin), ImagingParams::default(), initial)
        .frames(&cfg.world_frame, &cfg.probe_frame))
}

struct DdsIo {
    node: RosNode,
    targets: Subscription<PoseStamped>,
    image: Publisher<Image>,
    pose: Publisher<PoseStamped>,
    tick: tokio::time::Interval,
    shutdown: Shutdown,
}

impl Io for DdsIo {
    async fn next(&mut self) -> Option<Event> {
        tokio::select! {
            _ = self.tick.tick() => Some(Event::Tick(self.node.now())),
            t = self.targets.recv() => Some(Event::Target(t)),
            _ = self.shutdown.recv() => None,
        }
    }

    fn publish(&mut self, out: Output) {
        if let Err(e) = self.image.publish(out.image) {
            tracing::warn!("{e}");
        }
        if let Err(e) = self.pose.publish(out.pose) {
            tracing::warn!("{e}");
        }
    }

    fn rejected(&mut self, err: &TargetError) {
        tracing::warn!("{err}");
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("sim_probe", RosArgs::from_env()?, &Config::default())?;
    let mut sim = build(&cfg)?;
    let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / cfg.rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let targets = node.subscription(&cfg.target_topic, qos::reliable())?;
    let image = node.publisher(&cfg.image_topic, qos::sensor_data())?;
    let pose = node.publisher(&cfg.pose_topic, qos::reliable())?;
    tracing::info!("{} and {} at {} Hz; targets on {}", image.topic(), pose.topic(), cfg.rate_hz, targets.topic());
    let mut io = DdsIo { node, targets, image, pose, tick, shutdown: Shutdown::new()? };
    run(&mut io, &mut sim).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_configuration_is_refused_clearly() {
        let bad_mode = Config { mode: "robot".into(), volume: "x.mha".into(), ..Config::default() };
        assert!(build(&bad_mode).err().expect("refused").to_string().contains("robot"));
        let missing = Config { volume: "/nonexistent/v.mha".into(), ..Config::default() };
        assert!(build(&missing).err().expect("refused").to_string().contains("/nonexistent/v.mha"));
        let rate = Config { rate_hz: 0.0, ..Config::default() };
        assert!(build(&rate).err().expect("refused").to_string().contains("rate_hz"));
    }
}

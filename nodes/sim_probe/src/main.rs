//! The sim_probe node. Pose mode: publishes `/us/image_raw` and `/probe/pose` at `rate_hz`,
//! moves the probe on `/probe/target_pose`. Robot mode: a simulated iiwa follows
//! `/lbr/command/wrench`, publishes `/lbr/state` and the image at the probe's contact pose. Parameters: volume (empty = the default phantom),
//! mode, rate_hz, initial_pose ([x, y, z, qx, qy, qz, qw], empty = over the patient's middle),
//! skin_threshold, topics, frames.

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use sim_probe::node::{Event, Io, Output, SimProbe, TargetError, run};
use sim_probe::phantom::PhantomSpec;
use sim_probe::{ImagingParams, Pose, ProbeKinematics, Quat, SkinMap, Slicer};
use sononav_msgs::geometry_msgs::{PoseStamped, Transform, TransformStamped, Vector3};
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::tf2_msgs::TFMessage;
use sononav_runtime::{Inputs, Publisher, RosArgs, RosNode, qos};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Config {
    volume: String,
    mode: String,
    rate_hz: f64,
    /// Robot mode: `/lbr/state` rate (Hz).
    state_rate_hz: f64,
    /// Robot mode: Cartesian stiffness x, y, z (N/m), as set on the robot controller.
    stiffness: Vec<f64>,
    initial_pose: Vec<f64>,
    skin_threshold: f64,
    phantom_seed: i64,
    phantom_subject: i64,
    /// Which virtual patient when no volume is given: "v2" (the shipped models') or "v1".
    phantom_model: String,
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
            state_rate_hz: 200.0,
            stiffness: vec![2000.0, 2000.0, 50.0],
            initial_pose: vec![],
            skin_threshold: sim_probe::phantom::SKIN_THRESHOLD,
            phantom_seed: 0,
            phantom_subject: 0,
            phantom_model: "v2".into(),
            image_topic: "/us/image_raw".into(),
            pose_topic: "/probe/pose".into(),
            target_topic: "/probe/target_pose".into(),
            world_frame: "lbr_link_0".into(),
            probe_frame: "probe".into(),
        }
    }
}

/// The patient and the start pose.
fn patient(cfg: &Config) -> anyhow::Result<(sim_probe::Volume, SkinMap, Option<Pose>)> {
    if cfg.mode != "pose" && cfg.mode != "robot" {
        bail!("mode {:?}: expected \"pose\" or \"robot\"", cfg.mode);
    }
    let model = cfg.phantom_model.parse::<sim_probe::PhantomModel>().map_err(anyhow::Error::msg)?;
    let spec =
        PhantomSpec { seed: cfg.phantom_seed as u64, subject: cfg.phantom_subject as u32, model, ..Default::default() };
    if cfg.volume.is_empty() {
        tracing::info!("generating the default phantom (seed {}, subject {})", spec.seed, spec.subject);
    }
    let p = sim_probe::patient::load(&cfg.volume, &spec, cfg.skin_threshold).map_err(anyhow::Error::msg)?;
    let (volume, skin, default_pose) = (p.volume, p.skin, p.views.map(|v| v[0]));
    let initial = match cfg.initial_pose.as_slice() {
        [] => default_pose,
        [x, y, z, qx, qy, qz, qw] => Some(
            Pose::from_position_quat([*x, *y, *z], Quat { w: *qw, x: *qx, y: *qy, z: *qz }).context("initial_pose")?,
        ),
        other => bail!("initial_pose needs 7 numbers [x, y, z, qx, qy, qz, qw], got {}", other.len()),
    };
    Ok((volume, skin, initial))
}

fn build(cfg: &Config) -> anyhow::Result<(SimProbe, TFMessage)> {
    let (volume, skin, initial) = patient(cfg)?;
    let slicer = Slicer::new(&volume);
    let tf = patient_frame(cfg, &volume);
    let sim = SimProbe::new(slicer, ProbeKinematics::new(skin), ImagingParams::default(), initial)
        .frames(&cfg.world_frame, &cfg.probe_frame);
    Ok((sim, tf))
}

/// world → `patient`: the volume's first voxel and axes in the world frame (for viewers; the
/// volume's own geometry is in mm, this in m).
fn patient_frame(cfg: &Config, v: &sim_probe::Volume) -> TFMessage {
    let r = sim_probe::Mat3::from_columns(v.axes[0], v.axes[1], v.axes[2]);
    let q = Pose::new(r, [0.0; 3]).quat();
    let o = v.origin.map(|x| x / 1000.0);
    TFMessage {
        transforms: vec![TransformStamped {
            header: sononav_msgs::std_msgs::Header::new(
                sononav_msgs::builtin_interfaces::Time::default(),
                cfg.world_frame.clone(),
            ),
            child_frame_id: "patient".into(),
            transform: Transform {
                translation: Vector3 { x: o[0], y: o[1], z: o[2] },
                rotation: sononav_msgs::geometry_msgs::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w },
            },
        }],
    }
}

/// Robot mode: `/lbr/command/wrench` → simulated iiwa → `/lbr/state` at `state_rate_hz` and
/// the image at the probe's contact pose at `rate_hz`.
async fn run_robot(mut node: RosNode, cfg: &Config) -> anyhow::Result<()> {
    use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};
    let (volume, skin, initial) = patient(cfg)?;
    let kin = ProbeKinematics::new(skin);
    let start = match initial {
        Some(p) => p,
        None => {
            let (bx, by) = kin.skin.bounds();
            kin.upright((bx[0] + bx[1]) / 2.0, (by[0] + by[1]) / 2.0, 0.0)
        }
    };
    let tf_static = node.publisher::<TFMessage>("/tf_static", qos::latched())?;
    tf_static.publish(patient_frame(cfg, &volume))?;
    let chain = sononav_kinematics::Chain::iiwa7_probe();
    let mut robot = sim_probe::robot::SimRobot::new(chain, kin, &start)?;
    match cfg.stiffness.as_slice() {
        [x, y, z] if [x, y, z].iter().all(|k| k.is_finite() && **k > 0.0) => robot.stiffness = [*x, *y, *z],
        other => bail!("stiffness needs 3 positive numbers [x, y, z] N/m, got {other:?}"),
    }
    let slicer = Slicer::new(&volume);
    let params = ImagingParams::default();
    let state = node.publisher::<LBRState>("/lbr/state", qos::sensor_data())?;
    let image = node.publisher::<Image>(&cfg.image_topic, qos::sensor_data())?;
    let dt = 1.0 / cfg.state_rate_hz;
    let mut inputs = Inputs::new()?
        .topic(node.subscription::<LBRWrenchCommand>("/lbr/command/wrench", qos::sensor_data())?, RobotIn::Command)
        .every(std::time::Duration::from_secs_f64(dt), || RobotIn::State)
        .every(std::time::Duration::from_secs_f64(1.0 / cfg.rate_hz), || RobotIn::Image);
    let mut buf = vec![0u8; params.width * params.height];
    let mut failing = [false; 2];
    tracing::info!(
        "robot mode: /lbr/command/wrench → /lbr/state at {} Hz, images at {} Hz",
        cfg.state_rate_hz,
        cfg.rate_hz
    );
    while let Some(input) = inputs.recv().await {
        match input {
            RobotIn::Command(c) => {
                if let Err(e) = robot.command(&c) {
                    tracing::warn!("{e}");
                }
            }
            RobotIn::State => {
                robot.step(dt);
                warn_once(&mut failing[0], "/lbr/state", state.publish(robot.state(node.now().to_nanos())));
            }
            RobotIn::Image => {
                slicer.slice_into(&robot.probe_pose(), &params, &mut buf);
                let header = sononav_msgs::std_msgs::Header::new(node.now(), cfg.probe_frame.clone());
                let img = Image::mono8(header, params.width as u32, params.height as u32, buf.clone());
                warn_once(&mut failing[1], "/us/image_raw", image.publish(img));
            }
        }
    }
    Ok(())
}

/// The robot mode's inputs: a command, the state period, the image period.
enum RobotIn {
    Command(sononav_msgs::lbr_fri_idl::LBRWrenchCommand),
    State,
    Image,
}

/// The pose mode's inputs.
enum PoseIn {
    Tick,
    Target(PoseStamped),
}

/// Logs a failed publish once per streak of failures, and when it works again.
fn warn_once<E: std::fmt::Display>(failing: &mut bool, topic: &str, r: Result<(), E>) {
    match r {
        Err(e) if !*failing => {
            tracing::warn!("publishing {topic} failed: {e}");
            *failing = true;
        }
        Ok(()) if *failing => {
            tracing::info!("publishing {topic} works again");
            *failing = false;
        }
        _ => {}
    }
}

struct DdsIo {
    node: RosNode,
    inputs: Inputs<PoseIn>,
    image: Publisher<Image>,
    pose: Publisher<PoseStamped>,
}

impl Io for DdsIo {
    async fn next(&mut self) -> Option<Event> {
        Some(match self.inputs.recv().await? {
            PoseIn::Tick => Event::Tick(self.node.now()),
            PoseIn::Target(t) => Event::Target(t),
        })
    }

    fn publish(&mut self, out: Output) {
        self.image.send(out.image);
        self.pose.send(out.pose);
    }

    fn rejected(&mut self, err: &TargetError) {
        tracing::warn!("{err}");
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (node, cfg) = RosNode::start("sim_probe", RosArgs::from_env()?, &Config::default())?;
    if !(cfg.rate_hz > 0.0 && cfg.rate_hz <= 1000.0 && cfg.state_rate_hz > 0.0 && cfg.state_rate_hz <= 2000.0) {
        bail!("rate_hz {} must be in (0, 1000] and state_rate_hz {} in (0, 2000]", cfg.rate_hz, cfg.state_rate_hz);
    }
    if cfg.mode == "robot" {
        return run_robot(node, &cfg).await;
    }
    let mut node = node;
    let (mut sim, patient_tf) = build(&cfg)?;
    let tf_static = node.publisher::<TFMessage>("/tf_static", qos::latched())?;
    tf_static.publish(patient_tf)?;
    let inputs = Inputs::new()?
        .every(std::time::Duration::from_secs_f64(1.0 / cfg.rate_hz), || PoseIn::Tick)
        .topic(node.subscription(&cfg.target_topic, qos::reliable())?, PoseIn::Target);
    let image = node.publisher(&cfg.image_topic, qos::sensor_data())?;
    let pose = node.publisher(&cfg.pose_topic, qos::reliable())?;
    tracing::info!("{} and {} at {} Hz; targets on {}", image.topic(), pose.topic(), cfg.rate_hz, cfg.target_topic);
    let mut io = DdsIo { node, inputs, image, pose };
    run(&mut io, &mut sim).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_configuration_is_refused_clearly() {
        let bad_mode = Config { mode: "drone".into(), volume: "x.mha".into(), ..Config::default() };
        assert!(build(&bad_mode).err().expect("refused").to_string().contains("drone"));
        let missing = Config { volume: "/nonexistent/v.mha".into(), ..Config::default() };
        assert!(build(&missing).err().expect("refused").to_string().contains("/nonexistent/v.mha"));
    }
}

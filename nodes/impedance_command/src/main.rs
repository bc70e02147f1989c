//! The impedance_command node: `/probe/target_pose` + `/lbr/state` → `/lbr/command/wrench` at
//! `rate_hz`, `/probe/pose` (FK of the measured joints), `/joint_states`, the latched
//! `/robot_description` (the URDF), and `/scan/status` when a target is refused or the node
//! holds. Parameters: the CommandConfig fields (rate_hz,
//! velocity_fraction, contact_force_n, stiffness, damping, guard.*), urdf,
//! cartesian_target_topic (accepted targets re-published for Cartesian-pose drivers).

use anyhow::Context;
use impedance_command::{CommandConfig, Commander, Reject, Tick};
use serde::{Deserialize, Serialize};
use sononav_kinematics::geom::PoseError;
use sononav_kinematics::{Chain, Pose, Quat};
use sononav_msgs::geometry_msgs::TransformStamped;
use sononav_msgs::geometry_msgs::{self, PoseStamped};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};
use sononav_msgs::sensor_msgs::JointState;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::{Header, StringMsg};
use sononav_msgs::tf2_msgs::TFMessage;
use sononav_runtime::{Live, RosArgs, RosNode, Shutdown, qos};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
struct Config {
    #[serde(flatten)]
    command: CommandConfig,
    /// URDF with the arm and the probe link (empty = the shipped urdf/iiwa7_probe.urdf).
    urdf: String,
    world_frame: String,
    /// Also publish each accepted target here as geometry_msgs/PoseStamped, for
    /// Cartesian-pose drivers (empty = off).
    cartesian_target_topic: String,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            command: CommandConfig::default(),
            urdf: String::new(),
            world_frame: "lbr_link_0".into(),
            cartesian_target_topic: String::new(),
        }
    }
}

fn to_msg(p: &Pose) -> geometry_msgs::Pose {
    let q = p.quat();
    geometry_msgs::Pose {
        position: geometry_msgs::Point { x: p.translation[0], y: p.translation[1], z: p.translation[2] },
        orientation: geometry_msgs::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w },
    }
}

/// A target from the wire: finite, a unit quaternion (±1e-3, then normalised), in the world
/// frame (an empty frame means the world).
fn target_of(t: &PoseStamped, world: &str) -> Result<Pose, Reject> {
    if !t.header.frame_id.is_empty() && t.header.frame_id != world {
        return Err(Reject::WrongFrame(t.header.frame_id.clone(), world.to_string()));
    }
    let (p, o) = (&t.pose.position, &t.pose.orientation);
    Pose::from_position_quat([p.x, p.y, p.z], Quat { w: o.w, x: o.x, y: o.y, z: o.z }).map_err(|e| match e {
        PoseError::NonFinite => Reject::NonFinite("target pose"),
        PoseError::NotUnit(n) => Reject::NonUnitQuaternion(n),
    })
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    // While running, `ros2 param set` applies the motion parameters (through the commander's
    // own validation); the guard's limits, the rate, the URDF and the stiffness the robot
    // controller was set up with are read-only.
    let live = Live {
        names: vec!["velocity_fraction".into(), "contact_force_n".into()],
        validate: Box::new(|c: &Config| c.command.validate().map_err(|e| e.to_string())),
    };
    let (mut node, cfg, mut updates) =
        RosNode::start_live("impedance_command", RosArgs::from_env()?, &Config::default(), live)?;
    let (chain, urdf_text) = if cfg.urdf.is_empty() {
        (Chain::iiwa7_probe(), sononav_kinematics::chain::IIWA7_PROBE_URDF.to_string())
    } else {
        let path = std::path::Path::new(&cfg.urdf);
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", cfg.urdf))?;
        (Chain::from_urdf_file(path, "lbr_link_0", "lbr_link_ee", "probe")?, text)
    };
    let joint_names: Vec<String> = chain.joints.iter().map(|j| j.name.clone()).collect();
    let mut core = Commander::new(chain, cfg.command.clone()).context("configuration")?;
    let targets = node.subscription::<PoseStamped>("/probe/target_pose", qos::reliable())?;
    let states = node.subscription::<LBRState>("/lbr/state", qos::sensor_data())?;
    let command = node.publisher::<LBRWrenchCommand>("/lbr/command/wrench", qos::sensor_data())?;
    let pose = node.publisher::<PoseStamped>("/probe/pose", qos::reliable())?;
    let status = node.publisher::<ScanStatus>("/scan/status", qos::reliable())?;
    // The robot description (latched, like robot_state_publisher's) and the joint states.
    let description = node.publisher::<StringMsg>("/robot_description", qos::latched())?;
    description.publish(StringMsg { data: urdf_text })?;
    let joint_states = node.publisher::<JointState>("/joint_states", qos::reliable())?;
    // tf2: the fixed links once (latched), the joints with every state (stamped as /probe/pose).
    let tf = node.publisher::<TFMessage>("/tf", qos::reliable())?;
    let tf_static = node.publisher::<TFMessage>("/tf_static", qos::latched())?;
    let tf_of = |list: Vec<(String, String, Pose)>, stamp: sononav_msgs::builtin_interfaces::Time| TFMessage {
        transforms: list
            .into_iter()
            .map(|(parent, child, p)| {
                let q = p.quat();
                TransformStamped {
                    header: Header::new(stamp, parent),
                    child_frame_id: child,
                    transform: geometry_msgs::Transform {
                        translation: geometry_msgs::Vector3 {
                            x: p.translation[0],
                            y: p.translation[1],
                            z: p.translation[2],
                        },
                        rotation: geometry_msgs::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w },
                    },
                }
            })
            .collect(),
    };
    tf_static.publish(tf_of(core.chain().static_transforms(), node.now()))?;
    let cartesian = if cfg.cartesian_target_topic.is_empty() {
        None
    } else {
        Some(node.publisher::<PoseStamped>(&cfg.cartesian_target_topic, qos::reliable())?)
    };
    let mut shutdown = Shutdown::new()?;
    let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(core.dt()));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let report = |why: &Reject, holding: bool, node: &RosNode| {
        tracing::warn!("{why}");
        let msg = ScanStatus {
            header: Header::new(node.now(), cfg.world_frame.clone()),
            state: if holding { ScanStatus::STATE_HOLDING } else { ScanStatus::STATE_FAILED },
            detail: format!("impedance_command: {why}"),
            ..Default::default()
        };
        if let Err(e) = status.publish(msg) {
            tracing::warn!("{e}");
        }
    };
    let mut last_kind = None;
    let mut publish_failing = false;
    let start = std::time::Instant::now();
    let wall_ns = || start.elapsed().as_nanos() as i64;
    tracing::info!("commanding at {} Hz", cfg.command.rate_hz);
    loop {
        tokio::select! {
            s = states.recv() => {
                let now = node.now();
                match core.on_state(&s) {
                    Ok(()) => {
                        let _ = joint_states.publish(JointState {
                            header: Header::new(now, ""),
                            name: joint_names.clone(),
                            position: s.measured_joint_position.to_vec(),
                            velocity: vec![],
                            effort: vec![],
                        });
                        let _ = tf.publish(tf_of(core.chain().joint_transforms(&s.measured_joint_position), now));
                        if let Some(p) = core.measured_pose() {
                            let _ = pose.publish(PoseStamped { header: Header::new(now, cfg.world_frame.clone()), pose: to_msg(&p) });
                        }
                    }
                    Err(why) => report(&why, false, &node),
                }
            }
            t = targets.recv() => {
                let result = target_of(&t, &cfg.world_frame).and_then(|p| core.on_target(&p, node.now().to_nanos(), wall_ns()));
                match result {
                    Ok(_) => {
                        if let Some(p) = &cartesian {
                            let _ = p.publish(PoseStamped { header: Header::new(node.now(), cfg.world_frame.clone()), pose: t.pose });
                        }
                    }
                    Err(why) => report(&why, why.is_transient(), &node),
                }
            }
            _ = tick.tick() => {
                let out = core.tick(node.now().to_nanos(), wall_ns());
                let (cmd, why) = match out {
                    Tick::Idle => (None, None),
                    Tick::Command(c) => (Some(c), None),
                    Tick::Hold(c, why) => (Some(c), Some(why)),
                    Tick::Silent(why) => (None, Some(why)),
                };
                // Each new kind of hold reason is reported once, until commanding resumes.
                match &why {
                    Some(w) => {
                        let kind = std::mem::discriminant(w);
                        if last_kind != Some(kind) {
                            // A stalled state holds and waits (the coordinator sees the stall
                            // itself); anything else also fails the goal.
                            report(w, w.is_transient(), &node);
                            last_kind = Some(kind);
                        }
                    }
                    None => {
                        if last_kind.take().is_some() {
                            tracing::info!("commanding again");
                        }
                    }
                }
                if let Some(c) = cmd
                    && let Err(e) = command.publish(c)
                {
                    // Once per failure streak: the driver sees no command and stops on its own.
                    if !publish_failing {
                        tracing::error!("publishing /lbr/command/wrench failed: {e}");
                    }
                    publish_failing = true;
                } else {
                    publish_failing = false;
                }
            }
            c = updates.recv() => {
                match core.set_config(c.command) {
                    Ok(()) => tracing::info!(
                        "now velocity_fraction {}, contact_force_n {} N",
                        core.config().velocity_fraction,
                        core.config().contact_force_n
                    ),
                    Err(e) => tracing::error!("parameter change not applied: {e}"),
                }
            }
            _ = shutdown.recv() => break,
        }
    }
    Ok(())
}

//! The impedance_command node: `/probe/target_pose` + `/lbr/state` → `/lbr/command/wrench` at
//! `rate_hz`, `/probe/pose` (FK of the measured joints), `/joint_states`, the latched
//! `/robot_description` (the URDF), and `/scan/status` when a target is refused or the node
//! holds. Parameters: the CommandConfig fields (rate_hz,
//! velocity_fraction, contact_force_n, stiffness, damping, guard.*), urdf,
//! cartesian_target_topic (accepted targets re-published for Cartesian-pose drivers).

use anyhow::Context;
use impedance_command::{CommandConfig, Commander, Reject, Tick};
use serde::{Deserialize, Serialize};
use sononav_kinematics::{Chain, Pose, Quat};
use sononav_msgs::geometry_msgs::TransformStamped;
use sononav_msgs::geometry_msgs::{self, PoseStamped};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};
use sononav_msgs::sensor_msgs::JointState;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::{Header, StringMsg};
use sononav_msgs::tf2_msgs::TFMessage;
use sononav_runtime::{RosArgs, RosNode, Shutdown, qos};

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

fn from_msg(p: &geometry_msgs::Pose) -> Option<Pose> {
    let o = &p.orientation;
    Pose::from_position_quat([p.position.x, p.position.y, p.position.z], Quat { w: o.w, x: o.x, y: o.y, z: o.z }).ok()
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    let (mut node, cfg) = RosNode::start("impedance_command", RosArgs::from_env()?, &Config::default())?;
    let (chain, urdf_text) = if cfg.urdf.is_empty() {
        (Chain::iiwa7_probe(), sononav_kinematics::chain::IIWA7_PROBE_URDF.to_string())
    } else {
        let path = std::path::Path::new(&cfg.urdf);
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", cfg.urdf))?;
        (Chain::from_urdf_file(path, "lbr_link_0", "lbr_link_ee", "probe")?, text)
    };
    let joint_names: Vec<String> = chain.joints.iter().map(|j| j.name.clone()).collect();
    let mut core = Commander::new(chain, cfg.command.clone()).map_err(anyhow::Error::msg).context("configuration")?;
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
    tf_static.publish(tf_of(core.chain.static_transforms(), node.now()))?;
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
    let mut holding = false;
    tracing::info!("commanding at {} Hz", cfg.command.rate_hz);
    loop {
        tokio::select! {
            s = states.recv() => {
                let now = node.now();
                match core.on_state(s.measured_joint_position, now.to_nanos()) {
                    Ok(()) => {
                        let _ = joint_states.publish(JointState {
                            header: Header::new(now, ""),
                            name: joint_names.clone(),
                            position: s.measured_joint_position.to_vec(),
                            velocity: vec![],
                            effort: vec![],
                        });
                        let _ = tf.publish(tf_of(core.chain.joint_transforms(&s.measured_joint_position), now));
                        if let Some(p) = core.measured_pose() {
                            let _ = pose.publish(PoseStamped { header: Header::new(now, cfg.world_frame.clone()), pose: to_msg(&p) });
                        }
                    }
                    Err(why) => report(&why, false, &node),
                }
            }
            t = targets.recv() => {
                let result = match from_msg(&t.pose) {
                    Some(p) if t.header.frame_id.is_empty() || t.header.frame_id == cfg.world_frame => core.on_target(&p, node.now().to_nanos()),
                    Some(_) => Err(Reject::NonFinite("frame (target not in the world frame)")),
                    None => Err(Reject::NonFinite("target pose")),
                };
                match result {
                    Ok(_) => {
                        if let Some(p) = &cartesian {
                            let _ = p.publish(PoseStamped { header: Header::new(node.now(), cfg.world_frame.clone()), pose: t.pose });
                        }
                    }
                    Err(why) => report(&why, false, &node),
                }
            }
            _ = tick.tick() => {
                match core.tick(node.now().to_nanos()) {
                    Tick::Idle => {}
                    Tick::Command(c) => {
                        holding = false;
                        let _ = command.publish(c);
                    }
                    Tick::Hold(c, why) => {
                        if !holding {
                            report(&why, true, &node);
                            holding = true;
                        }
                        let _ = command.publish(c);
                    }
                }
            }
            _ = shutdown.recv() => break,
        }
    }
    Ok(())
}

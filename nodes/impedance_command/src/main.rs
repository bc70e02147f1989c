//! The impedance_command node: `/probe/target_pose` + `/lbr/state` → `/lbr/command/wrench` at
//! `rate_hz`, `/probe/pose` (FK of the measured joints), `/joint_states`, the latched
//! `/robot_description` (the URDF), and `/scan/status` when a target is refused or the node
//! holds; its logic is [`impedance_command::node`], wired here to the runtime. Parameters: the
//! CommandConfig fields (rate_hz, velocity_fraction, contact_force_n, stiffness, damping,
//! guard.*), urdf, cartesian_target_topic (accepted targets re-published for Cartesian-pose
//! drivers).

use anyhow::Context;
use impedance_command::node::{CommandNode, Input, Io, Out, SendError, run};
use impedance_command::{CommandConfig, Commander};
use serde::{Deserialize, Serialize};
use sononav_kinematics::Chain;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};
use sononav_msgs::sensor_msgs::JointState;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::StringMsg;
use sononav_msgs::tf2_msgs::TFMessage;
use sononav_runtime::params::Refused;
use sononav_runtime::{Inputs, Live, Publisher, RosArgs, RosNode, qos};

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

struct DdsIo {
    node: RosNode,
    inputs: Inputs<Input>,
    start: std::time::Instant,
    command: Publisher<LBRWrenchCommand>,
    pose: Publisher<PoseStamped>,
    joint_states: Publisher<JointState>,
    tf: Publisher<TFMessage>,
    cartesian: Option<Publisher<PoseStamped>>,
    status: Publisher<ScanStatus>,
}

impl Io for DdsIo {
    async fn recv(&mut self) -> Option<Input> {
        self.inputs.recv().await
    }
    fn now(&self) -> i64 {
        self.node.now().to_nanos()
    }
    fn wall_ns(&self) -> i64 {
        self.start.elapsed().as_nanos() as i64
    }
    fn command(&mut self, command: LBRWrenchCommand) -> Result<(), SendError> {
        self.command.publish(command).map_err(|e| SendError(e.to_string()))
    }
    fn send(&mut self, out: Out) {
        match out {
            Out::Pose(p) => self.pose.send(p),
            Out::Joints(j) => self.joint_states.send(j),
            Out::Tf(t) => self.tf.send(t),
            Out::CartesianTarget(t) => {
                if let Some(p) = &self.cartesian {
                    p.send(t);
                }
            }
            Out::Status(s) => self.status.send(s),
        }
    }
}

/// The chain and the URDF text: the shipped iiwa 7 + probe, or the file `urdf`.
fn load_chain(urdf: &str) -> anyhow::Result<(Chain, String)> {
    if urdf.is_empty() {
        return Ok((Chain::iiwa7_probe(), sononav_kinematics::chain::IIWA7_PROBE_URDF.to_string()));
    }
    let path = std::path::Path::new(urdf);
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {urdf}"))?;
    Ok((Chain::from_urdf_file(path, "lbr_link_0", "lbr_link_ee", "probe")?, text))
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    // While running, `ros2 param set` applies the motion parameters (through the commander's
    // own validation); the guard's limits, the rate, the URDF and the stiffness the robot
    // controller was set up with are read-only.
    let live = Live {
        names: vec!["velocity_fraction".into(), "contact_force_n".into()],
        validate: Box::new(|c: &Config| c.command.validate().map_err(|e| Refused(e.to_string()))),
    };
    let (mut node, cfg, updates) =
        RosNode::start_live("impedance_command", RosArgs::from_env()?, &Config::default(), live)?;
    let (chain, urdf_text) = load_chain(&cfg.urdf)?;
    let mut core =
        CommandNode::new(Commander::new(chain, cfg.command.clone()).context("configuration")?, &cfg.world_frame);
    // The robot description (latched, like robot_state_publisher's) and the fixed links.
    let description = node.publisher::<StringMsg>("/robot_description", qos::latched())?;
    description.publish(StringMsg { data: urdf_text })?;
    let tf_static = node.publisher::<TFMessage>("/tf_static", qos::latched())?;
    tf_static.publish(core.static_tf(node.now()))?;
    let period = std::time::Duration::from_secs_f64(core.commander().dt());
    let inputs = Inputs::new()?
        .topic(node.subscription::<LBRState>("/lbr/state", qos::sensor_data())?, Input::State)
        .topic(node.subscription::<PoseStamped>("/probe/target_pose", qos::reliable())?, Input::Target)
        .every(period, || Input::Tick)
        .stream(futures::stream::unfold(updates, |mut u| async move {
            let c = u.recv().await;
            Some((Input::Config(c.command), u))
        }));
    let cartesian = if cfg.cartesian_target_topic.is_empty() {
        None
    } else {
        Some(node.publisher::<PoseStamped>(&cfg.cartesian_target_topic, qos::reliable())?)
    };
    let mut io = DdsIo {
        command: node.publisher("/lbr/command/wrench", qos::sensor_data())?,
        pose: node.publisher("/probe/pose", qos::reliable())?,
        joint_states: node.publisher("/joint_states", qos::reliable())?,
        tf: node.publisher("/tf", qos::reliable())?,
        status: node.publisher("/scan/status", qos::reliable())?,
        cartesian,
        inputs,
        start: std::time::Instant::now(),
        node,
    };
    tracing::info!("commanding at {} Hz", cfg.command.rate_hz);
    run(&mut io, &mut core).await;
    // Keep the latched publishers alive to the end.
    drop((description, tf_static));
    Ok(())
}

//! The impedance_command node's logic without DDS: `/lbr/state`, `/probe/target_pose`, the
//! control tick and `ros2 param set` changes in; `/lbr/command/wrench`, `/probe/pose`,
//! `/joint_states`, `/tf` (and accepted targets for Cartesian-pose drivers) out, with a
//! `/scan/status` report for every refused target and for each new kind of hold. `main.rs`
//! wires an [`Io`] to the runtime; tests wire one to channels. Times in ns.

use crate::{CommandConfig, Commander, Reject, Tick};
use scan_model::msg::to_msg;
use sononav_kinematics::Pose;
use sononav_kinematics::geom::PoseError;
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::{self, PoseStamped, TransformStamped};
use sononav_msgs::lbr_fri_idl::{LBRState, LBRWrenchCommand};
use sononav_msgs::sensor_msgs::JointState;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::Header;
use sononav_msgs::tf2_msgs::TFMessage;

/// One input of the node.
#[derive(Debug, Clone)]
pub enum Input {
    State(LBRState),
    Target(PoseStamped),
    /// One control period.
    Tick,
    /// A configuration `ros2 param set` changed (already validated by the runtime).
    Config(CommandConfig),
}

/// One message the node sends (besides the command, whose sending can fail).
#[derive(Debug, Clone)]
pub enum Out {
    /// `/probe/pose`: FK of the measured joints.
    Pose(PoseStamped),
    /// `/joint_states`.
    Joints(JointState),
    /// `/tf`: the joints' transforms.
    Tf(TFMessage),
    /// An accepted target, for Cartesian-pose drivers (an Io without one drops it).
    CartesianTarget(PoseStamped),
    /// `/scan/status`: a refused target or a hold.
    Status(ScanStatus),
}

/// The node's inputs and outputs.
#[allow(async_fn_in_trait)]
pub trait Io {
    /// The next input; `None` at shutdown.
    async fn recv(&mut self) -> Option<Input>;
    /// ROS time (ns): the robot's and the stamps'.
    fn now(&self) -> i64;
    /// A monotonic wall clock (ns): the guard notices a ROS clock that stops.
    fn wall_ns(&self) -> i64;
    fn command(&mut self, command: LBRWrenchCommand) -> Result<(), SendError>;
    fn send(&mut self, out: Out);
}

/// A command that could not be sent (the transport's reason).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct SendError(pub String);

/// A target from the wire: finite, a unit quaternion (±1e-3, then normalised), in the world
/// frame (an empty frame means the world).
pub fn target_of(t: &PoseStamped, world: &str) -> Result<Pose, Reject> {
    if !t.header.frame_id.is_empty() && t.header.frame_id != world {
        return Err(Reject::WrongFrame(t.header.frame_id.clone(), world.to_string()));
    }
    scan_model::msg::from_msg(&t.pose).map_err(|e| match e {
        PoseError::NonFinite => Reject::NonFinite("target pose"),
        PoseError::NotUnit(n) => Reject::NonUnitQuaternion(n),
    })
}

/// Transforms (parent, child, parent_from_child) as a tf2 message stamped `stamp`.
pub fn tf_of(list: Vec<(String, String, Pose)>, stamp: Time) -> TFMessage {
    let transforms = list
        .into_iter()
        .map(|(parent, child, p)| {
            let m = to_msg(&p);
            let t = geometry_msgs::Vector3 { x: m.position.x, y: m.position.y, z: m.position.z };
            TransformStamped {
                header: Header::new(stamp, parent),
                child_frame_id: child,
                transform: geometry_msgs::Transform { translation: t, rotation: m.orientation },
            }
        })
        .collect();
    TFMessage { transforms }
}

/// The node: the commander and what it has reported.
pub struct CommandNode {
    core: Commander,
    world_frame: String,
    joint_names: Vec<String>,
    /// The kind of the hold last reported (each new kind is reported once).
    last_kind: Option<std::mem::Discriminant<Reject>>,
    publish_failing: bool,
}

impl CommandNode {
    pub fn new(core: Commander, world_frame: &str) -> CommandNode {
        let joint_names = core.chain().joints.iter().map(|j| j.name.clone()).collect();
        CommandNode { core, world_frame: world_frame.into(), joint_names, last_kind: None, publish_failing: false }
    }

    pub fn commander(&self) -> &Commander {
        &self.core
    }

    /// The fixed links (for `/tf_static`).
    pub fn static_tf(&self, stamp: Time) -> TFMessage {
        tf_of(self.core.chain().static_transforms(), stamp)
    }

    fn report<I: Io>(&self, io: &mut I, why: &Reject, holding: bool) {
        self.report_as(io, why, holding, "");
    }

    fn report_as<I: Io>(&self, io: &mut I, why: &Reject, holding: bool, kind: &str) {
        tracing::warn!("{kind}{why}");
        io.send(Out::Status(ScanStatus {
            header: Header::new(Time::from_nanos(io.now()), self.world_frame.clone()),
            state: if holding { ScanStatus::STATE_HOLDING } else { ScanStatus::STATE_FAILED },
            detail: format!("impedance_command: {kind}{why}"),
            ..Default::default()
        }));
    }

    /// One input.
    pub fn on<I: Io>(&mut self, io: &mut I, input: Input) {
        match input {
            Input::State(s) => self.on_state(io, &s),
            Input::Target(t) => self.on_target(io, t),
            Input::Tick => self.on_tick(io),
            Input::Config(c) => match self.core.set_config(c) {
                Ok(()) => tracing::info!(
                    "now velocity_fraction {}, contact_force_n {} N",
                    self.core.config().velocity_fraction,
                    self.core.config().contact_force_n
                ),
                Err(e) => tracing::error!("parameter change not applied: {e}"),
            },
        }
    }

    fn on_state<I: Io>(&mut self, io: &mut I, s: &LBRState) {
        if let Err(why) = self.core.on_state(s) {
            return self.report(io, &why, false);
        }
        let now = Time::from_nanos(io.now());
        io.send(Out::Joints(JointState {
            header: Header::new(now, ""),
            name: self.joint_names.clone(),
            position: s.measured_joint_position.to_vec(),
            velocity: vec![],
            effort: vec![],
        }));
        io.send(Out::Tf(tf_of(self.core.chain().joint_transforms(&s.measured_joint_position), now)));
        if let Some(p) = self.core.measured_pose() {
            io.send(Out::Pose(PoseStamped { header: Header::new(now, self.world_frame.clone()), pose: to_msg(&p) }));
        }
    }

    fn on_target<I: Io>(&mut self, io: &mut I, t: PoseStamped) {
        let result = target_of(&t, &self.world_frame).and_then(|p| self.core.on_target(&p, io.now(), io.wall_ns()));
        match result {
            Ok(_) => {
                let header = Header::new(Time::from_nanos(io.now()), self.world_frame.clone());
                io.send(Out::CartesianTarget(PoseStamped { header, pose: t.pose }));
            }
            // A target out of reach leaves the robot where it was going (the coordinator
            // ends its search there): marked so.
            Err(why) if why.is_unreachable() => self.report_as(io, &why, false, ScanStatus::DETAIL_UNREACHABLE),
            Err(why) => self.report(io, &why, why.is_transient()),
        }
    }

    fn on_tick<I: Io>(&mut self, io: &mut I) {
        let (cmd, why) = match self.core.tick(io.now(), io.wall_ns()) {
            Tick::Idle => (None, None),
            Tick::Command(c) => (Some(c), None),
            Tick::Hold(c, why) => (Some(c), Some(why)),
            Tick::Silent(why) => (None, Some(why)),
        };
        // Each new kind of hold reason is reported once, until commanding resumes.
        match &why {
            Some(w) => {
                let kind = std::mem::discriminant(w);
                if self.last_kind != Some(kind) {
                    // A stalled state holds and waits (the coordinator sees the stall itself);
                    // anything else also fails the goal.
                    self.report(io, w, w.is_transient());
                    self.last_kind = Some(kind);
                }
            }
            None => {
                if self.last_kind.take().is_some() {
                    tracing::info!("commanding again");
                }
            }
        }
        if let Some(c) = cmd
            && let Err(e) = io.command(c)
        {
            // Once per failure streak: the driver sees no command and stops on its own.
            if !self.publish_failing {
                tracing::error!("publishing /lbr/command/wrench failed: {e}");
            }
            self.publish_failing = true;
        } else {
            self.publish_failing = false;
        }
    }
}

/// Runs the node until its input ends.
pub async fn run<I: Io>(io: &mut I, node: &mut CommandNode) {
    while let Some(input) = io.recv().await {
        node.on(io, input);
    }
}

//! The impedance_command node's loop over channels (no DDS): robot states, targets, ticks and
//! parameter changes in; commands, poses, joint states, tf and status reports out.

mod common;

use common::probe_down;

use impedance_command::node::{CommandNode, Input, Io, Out, SendError, run};
use impedance_command::{CommandConfig, Commander};
use scan_model::msg::{from_msg, to_msg};
use sononav_kinematics::{Chain, Joints, Pose};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::lbr_fri_idl::LBRWrenchCommand;
use sononav_msgs::node::Timed;
use sononav_msgs::sensor_msgs::JointState;
use sononav_msgs::sononav_msgs::ScanStatus;
use sononav_msgs::std_msgs::Header;
use sononav_msgs::tf2_msgs::TFMessage;

const MS: i64 = 1_000_000;

#[derive(Debug, Default)]
struct Sent {
    commands: Vec<LBRWrenchCommand>,
    poses: Vec<PoseStamped>,
    joints: Vec<JointState>,
    tf: Vec<TFMessage>,
    cartesian: Vec<PoseStamped>,
    status: Vec<ScanStatus>,
}

struct ChanIo {
    inputs: Timed<Input>,
    sent: Sent,
    /// The transport refuses commands (a driver gone).
    broken: bool,
}

impl Io for ChanIo {
    fn now(&self) -> i64 {
        self.inputs.now()
    }
    fn wall_ns(&self) -> i64 {
        self.inputs.now()
    }
    async fn recv(&mut self) -> Option<Input> {
        self.inputs.pop()
    }
    fn command(&mut self, command: LBRWrenchCommand) -> Result<(), SendError> {
        if self.broken {
            return Err(SendError("no route".into()));
        }
        self.sent.commands.push(command);
        Ok(())
    }
    fn send(&mut self, out: Out) {
        let s = &mut self.sent;
        match out {
            Out::Pose(p) => s.poses.push(p),
            Out::Joints(j) => s.joints.push(j),
            Out::Tf(t) => s.tf.push(t),
            Out::CartesianTarget(t) => s.cartesian.push(t),
            Out::Status(st) => s.status.push(st),
        }
    }
}

/// A commanding wrench session's state of joints `q` at `t`, as an input.
fn state(q: Joints, t: i64) -> (i64, Input) {
    (t, Input::State(common::state(q, t)))
}

fn target(t: i64, p: &Pose, frame: &str) -> (i64, Input) {
    (t, Input::Target(PoseStamped { header: Header::new(Time::from_nanos(t), frame), pose: to_msg(p) }))
}

async fn drive(inputs: Vec<(i64, Input)>, broken: bool) -> (Sent, CommandNode) {
    let chain = Chain::iiwa7_probe();
    let mut node = CommandNode::new(Commander::new(chain, CommandConfig::default()).unwrap(), "lbr_link_0");
    let mut io = ChanIo { inputs: Timed::new(inputs), sent: Sent::default(), broken };
    run(&mut io, &mut node).await;
    (io.sent, node)
}

#[tokio::test(flavor = "current_thread")]
async fn states_give_pose_joints_and_tf_and_a_target_is_commanded_from_the_measured_joints() {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let p = chain.fk(&q);
    let goal = Pose::new(p.rotation, [p.translation[0] + 0.01, p.translation[1], p.translation[2]]);
    let inputs = vec![
        state(q, 0),
        target(MS, &goal, "lbr_link_0"),
        state(q, 2 * MS),
        (3 * MS, Input::Tick),
        (5 * MS, Input::Tick),
    ];
    let (sent, _) = drive(inputs, false).await;
    assert_eq!(sent.poses.len(), 2, "a pose per state");
    let measured = from_msg(&sent.poses[0].pose).unwrap();
    assert!(measured.distance(&p).0 < 1e-12, "/probe/pose is the FK of the measured joints");
    assert_eq!(sent.poses[0].header.frame_id, "lbr_link_0");
    assert_eq!(sent.joints[0].name.len(), 7);
    assert_eq!(sent.joints[0].position, q.to_vec());
    assert!(!sent.tf[0].transforms.is_empty());
    assert_eq!(sent.cartesian.len(), 1, "the accepted target goes to Cartesian drivers");
    assert_eq!(sent.commands.len(), 2, "one command per tick");
    // The first command starts from where the robot is: within one period's motion.
    let c = &sent.commands[0];
    let moved = (0..7).map(|i| (c.joint_position[i] - q[i]).abs()).fold(0.0, f64::max);
    assert!(moved > 0.0 && moved < 0.01, "joint step {moved} rad");
    assert!(sent.status.is_empty(), "nothing refused: {:?}", sent.status);
}

#[tokio::test(flavor = "current_thread")]
async fn bad_targets_are_reported_each_and_a_hold_reason_once() {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let p = chain.fk(&q);
    let nan = Pose::new(p.rotation, [f64::NAN, 0.0, 0.0]);
    // Beyond the arm's reach (outside the workspace box): marked unreachable for the coordinator.
    let far = Pose::new(p.rotation, [3.0, 0.0, p.translation[2]]);
    let mut inputs = vec![state(q, 0), target(MS, &p, "camera"), target(MS, &nan, ""), target(MS, &far, "")];
    // The state goes stale: many ticks, one report of the hold.
    inputs.extend((0..20).map(|k| (500 * MS + k * 2 * MS, Input::Tick)));
    let (sent, _) = drive(inputs, false).await;
    let details: Vec<&str> = sent.status.iter().map(|s| s.detail.as_str()).collect();
    assert_eq!(sent.status.len(), 4, "{details:?}");
    assert!(details.iter().all(|d| d.starts_with("impedance_command: ")), "{details:?}");
    assert!(details[0].contains("camera"), "{}", details[0]);
    assert_eq!(sent.status[0].state, ScanStatus::STATE_FAILED);
    assert!(details[1].to_lowercase().contains("finite"), "{}", details[1]);
    assert!(
        details[2].starts_with("impedance_command: unreachable target: ") && details[2].contains("workspace"),
        "{}",
        details[2]
    );
    assert_eq!(details.iter().filter(|d| d.contains("unreachable")).count(), 1, "{details:?}");
    assert_eq!(sent.status[2].state, ScanStatus::STATE_FAILED);
    assert!(sent.cartesian.is_empty(), "refused targets are not passed on");
    assert!(sent.status[3].state == ScanStatus::STATE_HOLDING || sent.status[3].state == ScanStatus::STATE_FAILED);
}

#[tokio::test(flavor = "current_thread")]
async fn a_broken_transport_and_parameter_changes_do_not_stop_the_loop() {
    let chain = Chain::iiwa7_probe();
    let q = probe_down(&chain);
    let cfg = CommandConfig { velocity_fraction: 0.1, ..Default::default() };
    let bad = CommandConfig { rate_hz: 1.0, ..Default::default() };
    let inputs = vec![
        state(q, 0),
        (MS, Input::Tick),
        (2 * MS, Input::Config(cfg.clone())),
        (3 * MS, Input::Config(bad)),
        state(q, 4 * MS),
        (5 * MS, Input::Tick),
    ];
    let (sent, node) = drive(inputs, true).await;
    assert!(sent.commands.is_empty());
    assert_eq!(sent.poses.len(), 2, "states are still read");
    assert_eq!(node.commander().config().velocity_fraction, 0.1, "the live change applied");
    assert_ne!(node.commander().config().rate_hz, 1.0, "the rate is not changed while running");
}

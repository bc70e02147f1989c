//! The coordinator node's loop over channels (no DDS): messages in, messages and action
//! answers out, as the node sends them to the runtime.

use coordinator::node::{CoordinatorNode, GoalEnd, Input, Io, NodeConfig, Out, run};
use coordinator::patient::SkinPatient;
use coordinator::{Config, Machine};
use scan_model::msg::{from_msg, to_msg};
use scan_model::{Mat3, Pose, ProbeKinematics, SkinMap};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::node::Timed;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{AcquireViewGoal, AcquireViewResult, NavigationQ, ScanStatus, ViewRecognition};
use sononav_msgs::std_msgs::Header;

const MS: i64 = 1_000_000;

/// What came out, in order: the node's messages and its answers to goals.
#[derive(Debug)]
enum Sent {
    Out(Out),
    Accepted,
    Rejected,
}

/// Inputs from a queue, each at its own time; outputs kept in order.
struct ChanIo {
    inputs: Timed<Input>,
    out: Vec<Sent>,
    accept: bool,
}

impl Io for ChanIo {
    async fn recv(&mut self) -> Option<Input> {
        self.inputs.pop()
    }
    fn now(&self) -> i64 {
        self.inputs.now()
    }
    fn send(&mut self, out: Out) {
        self.out.push(Sent::Out(out));
    }
    async fn accept_goal(&mut self) -> bool {
        self.out.push(Sent::Accepted);
        self.accept
    }
    async fn reject_goal(&mut self) {
        self.out.push(Sent::Rejected);
    }
}

/// A flat table 20 × 20 cm at z = 0.1 m.
fn node() -> CoordinatorNode {
    let skin = SkinMap { x0: 0.0, y0: 0.0, dx: 0.01, dy: 0.01, nx: 21, ny: 21, heights: vec![0.1; 441] };
    let kin = ProbeKinematics::new(skin);
    let m = Machine::new(Config::default(), SkinPatient::new(kin, Some(Config::default().max_move()))).unwrap();
    CoordinatorNode::new(
        NodeConfig {
            world_frame: "lbr_link_0".into(),
            min_nonzero: 0.3,
            checks: Default::default(),
            cranial: [0.0, 1.0],
        },
        m,
        vec![],
    )
}

fn start_pose() -> Pose {
    let down = Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
    Pose::new(down, [0.1, 0.1, 0.1])
}

fn header(t: i64) -> Header {
    Header::new(Time::from_nanos(t), "lbr_link_0")
}

fn pose_in(t: i64, p: &Pose) -> (i64, Input) {
    (t, Input::Pose(PoseStamped { header: header(t), pose: to_msg(p) }))
}

fn image_in(t: i64, fill: u8) -> (i64, Input) {
    let img = Image {
        header: header(t),
        height: 150,
        width: 150,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 150,
        data: vec![fill; 150 * 150],
    };
    (t, Input::Image(img))
}

fn answers(t: i64, stamp: i64, action: u8) -> [(i64, Input); 2] {
    let q = NavigationQ { header: header(stamp), q_values: [0.0; 10], action };
    let r = ViewRecognition { header: header(stamp), probabilities: [0.9, 0.05, 0.03, 0.02], ..Default::default() };
    [(t, Input::Decision(q)), (t, Input::Recognition(r))]
}

fn goal(t: i64, view: u8) -> (i64, Input) {
    (t, Input::Goal(AcquireViewGoal { view, max_steps: 0 }))
}

/// What came out, briefly (for failure messages).
fn kinds(out: &[Sent]) -> Vec<String> {
    out.iter()
        .map(|o| match o {
            Sent::Out(Out::Status(s)) => format!("Status({}, {:?})", s.state, s.detail),
            Sent::Out(Out::Markers(_)) => "Markers".into(),
            Sent::Out(Out::Target(_)) => "Target".into(),
            Sent::Out(Out::Feedback(f)) => format!("Feedback({})", f.step),
            Sent::Out(Out::Result(e, r)) => format!("Result({e:?}, {})", r.outcome),
            o => format!("{o:?}"),
        })
        .collect()
}

async fn drive(inputs: Vec<(i64, Input)>, accept: bool) -> Vec<Sent> {
    let mut io = ChanIo { inputs: Timed::new(inputs), out: vec![], accept };
    run(&mut io, &mut node()).await;
    io.out
}

#[tokio::test(flavor = "current_thread")]
async fn a_goal_steps_the_probe_feeds_back_and_a_cancel_ends_it() {
    let t0 = 1_000 * MS;
    let p0 = start_pose();
    let mut inputs = vec![pose_in(t0, &p0), image_in(t0, 80), goal(t0 + MS, 0), image_in(t0 + 40 * MS, 80)];
    inputs.extend(answers(t0 + 50 * MS, t0 + 40 * MS, 0));
    inputs.push((t0 + 60 * MS, Input::Cancel));
    let out = drive(inputs, true).await;
    assert!(out.iter().any(|o| matches!(o, Sent::Accepted)), "{:?}", kinds(&out));
    // Action 0 (+x of the probe, 5 mm): the first target.
    let target =
        out.iter().find_map(|o| if let Sent::Out(Out::Target(t)) = o { Some(t) } else { None }).expect("a target");
    let p = from_msg(&target.pose).unwrap();
    let (d, th) = p.distance(&p0);
    assert!((d - 0.005).abs() < 1e-9 && th < 1e-9, "{d} m, {th} rad");
    assert_eq!(target.header.frame_id, "lbr_link_0");
    let fb =
        out.iter().find_map(|o| if let Sent::Out(Out::Feedback(f)) = o { Some(f) } else { None }).expect("feedback");
    assert_eq!((fb.step, fb.candidates.len()), (1, 1), "P(PSL) 0.9 makes the pose a candidate");
    let step_status = out.iter().find_map(|o| match o {
        Sent::Out(Out::Status(s)) if s.detail == "coordinator: step 1" => Some(s),
        _ => None,
    });
    assert_eq!(step_status.expect("step status").header.stamp.to_nanos(), t0 + 40 * MS, "stamped with the image");
    match out.iter().rev().find(|o| matches!(o, Sent::Out(Out::Result(..)))) {
        Some(Sent::Out(Out::Result(GoalEnd::Canceled, r))) => {
            assert_eq!(r.outcome, AcquireViewResult::OUTCOME_CANCELED)
        }
        other => panic!("canceled result expected, got {other:?}"),
    }
    assert!(out.iter().any(|o| matches!(o, Sent::Out(Out::Markers(_)))), "markers on each step");
}

#[tokio::test(flavor = "current_thread")]
async fn bad_goals_are_rejected_and_shutdown_ends_a_goal_in_progress() {
    let t0 = 1_000 * MS;
    let p0 = start_pose();
    // No pose or image yet: rejected with the reason on /scan/status; a view byte of 7: rejected.
    let out = drive(vec![goal(t0, 0), pose_in(t0, &p0), image_in(t0, 80), goal(t0 + MS, 7)], true).await;
    assert_eq!(out.iter().filter(|o| matches!(o, Sent::Rejected)).count(), 2, "{:?}", kinds(&out));
    assert!(!out.iter().any(|o| matches!(o, Sent::Accepted | Sent::Out(Out::Result(..)))));
    assert!(out.iter().any(|o| matches!(o, Sent::Out(Out::Status(s)) if s.detail.contains("goal rejected"))));
    // Accepted, then the input ends (shutdown): the goal is canceled and answered.
    let out = drive(vec![pose_in(t0, &p0), image_in(t0, 80), goal(t0 + MS, 1)], true).await;
    assert!(out.iter().any(|o| matches!(o, Sent::Out(Out::Result(GoalEnd::Canceled, _)))), "{:?}", kinds(&out));
    // A goal the transport could not accept is not executed.
    let out = drive(vec![pose_in(t0, &p0), image_in(t0, 80), goal(t0 + MS, 1)], false).await;
    assert!(
        !out.iter().any(|o| matches!(o, Sent::Out(Out::Result(..)) | Sent::Out(Out::Feedback(_)))),
        "{:?}",
        kinds(&out)
    );
}

#[tokio::test(flavor = "current_thread")]
async fn lost_coupling_holds_and_malformed_inputs_are_dropped() {
    let t0 = 1_000 * MS;
    let p0 = start_pose();
    let mut bad = image_in(t0 + 10 * MS, 80);
    if let Input::Image(i) = &mut bad.1 {
        i.data.truncate(100);
    }
    let mut nan = pose_in(t0 + 10 * MS, &p0);
    if let Input::Pose(p) = &mut nan.1 {
        p.pose.position.x = f64::NAN;
    }
    let mut other_frame = pose_in(t0 + 10 * MS, &p0);
    if let Input::Pose(p) = &mut other_frame.1 {
        p.header.frame_id = "camera".into();
    }
    let inputs = vec![
        pose_in(t0, &p0),
        image_in(t0, 80),
        goal(t0 + MS, 2),
        bad,
        nan,
        other_frame,
        // Gel only: coupling lost → hold at the probe's pose, goal aborted with the reason.
        image_in(t0 + 40 * MS, 0),
    ];
    let out = drive(inputs, true).await;
    let holds: Vec<_> =
        out.iter().filter(|o| matches!(o, Sent::Out(Out::Status(s)) if s.state == ScanStatus::STATE_HOLDING)).collect();
    assert!(!holds.is_empty(), "{:?}", kinds(&out));
    let Some(Sent::Out(Out::Status(h))) = holds.first() else { unreachable!() };
    assert!(h.detail.contains("non-zero pixels"), "{}", h.detail);
    let held =
        out.iter().find_map(|o| if let Sent::Out(Out::Target(t)) = o { Some(t) } else { None }).expect("held target");
    assert!(from_msg(&held.pose).unwrap().distance(&p0).0 < 1e-9, "held where the probe is");
    assert!(matches!(
        out.iter().find(|o| matches!(o, Sent::Out(Out::Result(..)))),
        Some(Sent::Out(Out::Result(GoalEnd::Aborted, _)))
    ));
}

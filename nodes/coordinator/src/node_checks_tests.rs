//! The node with checks over a reactive rig: a robot that reaches each accepted target within
//! 10 ms (or refuses it as the guard would), a probe imaging a synthetic spine at 30 Hz, and
//! agents answering every image. The node's end must be the in-process chain's, pose for pose.

use crate::checks::{Checks, check_search, placed};
use crate::inproc::{SimProbe, run as run_inproc};
use crate::node::{CoordinatorNode, GoalEnd, Input, Io, NodeConfig, Out, run};
use crate::patient::SkinPatient;
use crate::test_images::{PX, W, image_over, spine_depth};
use crate::{Config, Machine, Nanos};
use scan_model::msg::{from_msg, to_msg};
use scan_model::{Pose, ProbeKinematics, SkinMap, StdView};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::geometry_msgs::PoseStamped;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::sononav_msgs::{AcquireViewGoal, AcquireViewResult, NavigationQ, ScanStatus, ViewRecognition};
use sononav_msgs::std_msgs::Header;
use std::collections::VecDeque;

const MS: Nanos = 1_000_000;

/// A flat back (z = 0), 30 × 40 cm around the origin.
fn kin() -> ProbeKinematics {
    let (nx, ny) = (31, 41);
    ProbeKinematics::new(SkinMap { x0: -0.15, y0: -0.2, dx: 0.01, dy: 0.01, nx, ny, heights: vec![0.0; nx * ny] })
}

/// The spine of `place`'s tests ([`spine_depth`]).
fn image(p: &Pose) -> Vec<u8> {
    image_over(p, spine_depth)
}

fn cfg() -> Config {
    Config { step: scan_model::StepConfig { max_steps: 4, ..Default::default() }, ..Default::default() }
}

fn header(t: Nanos) -> Header {
    Header::new(Time::from_nanos(t), "lbr_link_0")
}

struct Rig {
    now: Nanos,
    queue: VecDeque<Input>,
    pose: Pose,
    target: Option<Pose>,
    /// The guard refuses these targets (the robot stays).
    refuse: fn(&Pose) -> bool,
    action: u8,
    view: StdView,
    /// Cancel once this many sweep images were taken.
    cancel_after: Option<usize>,
    images_after_search: usize,
    searching: bool,
    targets: Vec<Pose>,
    result: Option<(GoalEnd, AcquireViewResult)>,
    /// The coordinator's end status (succeeded / failed): a recording's table comes from it.
    end_status: Option<ScanStatus>,
    refused: usize,
    /// Sent once the first image came (a goal needs fresh inputs).
    goal: Option<AcquireViewGoal>,
    rejected: bool,
}

impl Io for Rig {
    async fn recv(&mut self) -> Option<Input> {
        if let Some(i) = self.queue.pop_front() {
            return Some(i);
        }
        if self.result.is_some()
            || self.now > 1_200_000 * MS
            || (self.goal.is_none() && self.now > 1_100 * MS && self.rejected)
        {
            return None;
        }
        self.now += 10 * MS;
        if let Some(t) = self.target.take() {
            self.pose = t;
        }
        self.queue.push_back(Input::Pose(PoseStamped { header: header(self.now), pose: to_msg(&self.pose) }));
        if self.now % (30 * MS) == 0 {
            let img = Image {
                header: header(self.now),
                height: W as u32,
                width: W as u32,
                encoding: "mono8".into(),
                is_bigendian: 0,
                step: W as u32,
                data: image(&self.pose),
            };
            self.queue.push_back(Input::Image(img));
            let q = NavigationQ { header: header(self.now), q_values: [0.0; 10], action: self.action };
            let mut probabilities = [0.02; 4];
            probabilities[self.view as usize] = 0.9;
            let r = ViewRecognition { header: header(self.now), probabilities, ..Default::default() };
            self.queue.push_back(Input::Decision(q));
            self.queue.push_back(Input::Recognition(r));
            if !self.searching {
                self.images_after_search += 1;
            }
            if self.cancel_after.is_some_and(|n| self.images_after_search == n) {
                self.queue.push_back(Input::Cancel);
            }
        }
        if self.now % (20 * MS) == 0 {
            self.queue.push_back(Input::Tick);
        }
        if self.now == 1_050 * MS
            && let Some(g) = self.goal.take()
        {
            self.queue.push_back(Input::Goal(g));
        }
        self.queue.pop_front()
    }
    fn now(&self) -> Nanos {
        self.now
    }
    fn send(&mut self, out: Out) {
        match out {
            Out::Target(t) => {
                let p = from_msg(&t.pose).unwrap();
                self.targets.push(p);
                if (self.refuse)(&p) {
                    self.refused += 1;
                    let detail = "impedance_command: no inverse-kinematics solution".into();
                    let s = ScanStatus {
                        header: header(self.now),
                        state: ScanStatus::STATE_FAILED,
                        detail,
                        ..Default::default()
                    };
                    self.queue.push_back(Input::Status(s));
                } else {
                    self.target = Some(p);
                }
            }
            Out::Status(s) => {
                self.searching = !s.detail.contains("sweep images");
                if matches!(s.state, ScanStatus::STATE_SUCCEEDED | ScanStatus::STATE_FAILED) {
                    self.end_status = Some(s);
                }
            }
            Out::Result(e, r) => self.result = Some((e, r)),
            _ => {}
        }
    }
    async fn accept_goal(&mut self) -> bool {
        true
    }
    async fn reject_goal(&mut self) {
        self.rejected = true;
    }
}

fn node(checks: Checks) -> CoordinatorNode {
    let m = Machine::new(cfg(), SkinPatient::new(kin(), Some(cfg().max_move()))).unwrap();
    CoordinatorNode::new(
        NodeConfig { world_frame: "lbr_link_0".into(), min_nonzero: 0.3, checks, cranial: [0.0, 1.0] },
        m,
        vec![],
    )
}

fn rig(start: Pose, view: StdView, refuse: fn(&Pose) -> bool, cancel_after: Option<usize>) -> Rig {
    let goal = AcquireViewGoal { view: view as u8, max_steps: 0 };
    Rig {
        now: 1_000 * MS,
        queue: VecDeque::from([Input::Pose(PoseStamped { header: header(1_000 * MS), pose: to_msg(&start) })]),
        goal: Some(goal),
        rejected: false,
        pose: start,
        target: None,
        refuse,
        action: 0,
        view,
        cancel_after,
        images_after_search: 0,
        searching: true,
        targets: vec![],
        result: None,
        end_status: None,
        refused: 0,
    }
}

/// The in-process probe of [`crate::inproc::run`] over the same patient and images.
struct Probe(Pose);
impl SimProbe for Probe {
    fn move_to(&mut self, pose: &Pose) {
        self.0 = *pose;
    }
    fn pose(&self) -> Pose {
        self.0
    }
    fn coupled(&self) -> bool {
        true
    }
}

/// The in-process chain: search, checks, a second search from a moved pose, checks, placement.
fn in_process(start: Pose, view: StdView, checks: &Checks, refuse: fn(&Pose) -> bool) -> (Pose, u32) {
    let kin = kin();
    let image_at = |x: f64, y: f64, yaw: f64| {
        let p = kin.upright(x, y, yaw);
        (p, if refuse(&p) { vec![] } else { image(&p) })
    };
    let imaging = (W, W, PX);
    let mut probe = Probe(start);
    // A machine per search, as `rl_policy::dual` runs them (its clock starts anew each time).
    let search = |probe: &mut Probe| {
        let mut m = Machine::new(cfg(), SkinPatient::new(kin.clone(), Some(cfg().max_move()))).unwrap();
        let mut p = [0.02; 4];
        p[view as usize] = 0.9;
        run_inproc(&mut m, probe, view, 4, |_| 0, |_| p).unwrap().finish
    };
    let f = search(&mut probe);
    let mut steps = f.steps;
    let mut c = check_search(view, &f.final_pose, &kin, [0.0, 1.0], checks, imaging, image_at);
    if c.moved() {
        probe.0 = c.pose;
        let f2 = search(&mut probe);
        steps += f2.steps;
        c = check_search(view, &f2.final_pose, &kin, [0.0, 1.0], checks, imaging, image_at);
    }
    let end = placed(view, &c.pose, &kin, [0.0, 1.0], &checks.place.unwrap(), imaging, image_at);
    (end, steps)
}

async fn drive(checks: Checks, r: &mut Rig) {
    let mut n = node(checks);
    run(r, &mut n).await;
}

/// A PSL goal from `start` through the node with `refuse` as the guard; asserts it succeeded
/// where the in-process chain ends. Returns the rig, the result and the chain's steps.
async fn ends_as_in_process(checks: Checks, refuse: fn(&Pose) -> bool) -> (Rig, AcquireViewResult, u32) {
    let start = kin().upright(-0.01, 0.01, 0.0);
    let (want, steps) = in_process(start, StdView::Psl, &checks, refuse);
    let mut r = rig(start, StdView::Psl, refuse, None);
    drive(checks, &mut r).await;
    let (end, res) = r.result.clone().expect("a result");
    assert_eq!(end, GoalEnd::Succeeded, "{}", res.message);
    let got = from_msg(&res.final_pose.pose).unwrap();
    let (d, th) = got.distance(&want);
    assert!(d < 1e-9 && th < 1e-9, "node {got:?} vs in process {want:?}");
    (r, res, steps)
}

/// A PSL search that ends 30 mm across the spine: the midline sweep moves it onto PSL's line,
/// it searches again, and the placement stands it there; the node ends where the in-process
/// chain does, every move within the guard's bound.
#[tokio::test(flavor = "current_thread")]
async fn with_checks_the_node_ends_where_the_in_process_chain_does() {
    let (r, res, steps) = ends_as_in_process(Checks::parse("lc+ml+fp").unwrap(), |_| false).await;
    let want = from_msg(&res.final_pose.pose).unwrap();
    assert_eq!(res.steps, steps, "the steps of both searches");
    assert_eq!(steps, 8, "two searches of 4 steps: the check moved the first");
    let end_status = r.end_status.as_ref().expect("an end status");
    assert_eq!(end_status.step, steps, "the end status carries the result's steps (the bag's table)");
    assert_eq!(end_status.header.stamp.to_nanos(), res.image_stamp.to_nanos());
    // On PSL's line (9 mm to the patient's left of the midline, world +x here), upright.
    assert!((want.translation[0] * 1e3 - 9.0).abs() < 2.5 && want.tilt() < 1e-9, "{want:?}");
    assert!(res.message.contains("placed after the checks"), "{}", res.message);
    assert!(res.image_stamp.to_nanos() > 0, "an image at the placed pose");
    let (max_m, max_rad) = cfg().max_move();
    let mut at = kin().upright(-0.01, 0.01, 0.0);
    for t in &r.targets {
        let (d, th) = at.distance(t);
        assert!(d <= max_m + 1e-9 && th <= max_rad + 1e-9, "a move of {d} m / {th} rad");
        at = *t;
    }
    assert!(r.targets.len() > 500, "every sweep image a move ({} targets)", r.targets.len());
}

/// Targets the guard refuses (here all 5 cm or more to the patient's left) leave their sweep
/// images out and the goal goes on: the node still ends where the chain without those images does.
#[tokio::test(flavor = "current_thread")]
async fn refused_sweep_moves_leave_their_images_out() {
    let far_left = |p: &Pose| p.translation[0] >= 0.05;
    let (r, _, _) = ends_as_in_process(Checks::parse("ml+fp").unwrap(), far_left).await;
    assert!(r.refused > 50, "{} refusals", r.refused);
}

/// A cancel while the sweeps run holds the probe where it is and ends the goal canceled; so
/// does a shutdown.
#[tokio::test(flavor = "current_thread")]
async fn a_cancel_during_the_sweeps_holds_and_ends_the_goal() {
    let checks = Checks::parse("lc+ml+fp").unwrap();
    let start = kin().upright(-0.01, 0.01, 0.0);
    let mut r = rig(start, StdView::Psl, |_| false, Some(40));
    drive(checks, &mut r).await;
    let (end, res) = r.result.as_ref().expect("a result");
    assert_eq!(*end, GoalEnd::Canceled, "{}", res.message);
    assert_eq!(res.outcome, AcquireViewResult::OUTCOME_CANCELED);
    let hold = *r.targets.last().unwrap();
    let (d, _) = hold.distance(&from_msg(&res.final_pose.pose).unwrap());
    assert!(d < 2e-3, "held where it was: {d} m");
    // Shut down mid-sweep: the node's input ends, and the goal with it.
    let mut r = rig(start, StdView::Psl, |_| false, None);
    let mut n = node(checks);
    let mut io = Limited { rig: &mut r, left: 3000 };
    run(&mut io, &mut n).await;
    let (end, _) = r.result.as_ref().expect("a result at shutdown");
    assert_eq!(*end, GoalEnd::Canceled);
}

/// The rig whose input ends after `left` inputs (a shutdown).
struct Limited<'a> {
    rig: &'a mut Rig,
    left: usize,
}
impl Io for Limited<'_> {
    async fn recv(&mut self) -> Option<Input> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        self.rig.recv().await
    }
    fn now(&self) -> Nanos {
        self.rig.now()
    }
    fn send(&mut self, out: Out) {
        self.rig.send(out)
    }
    async fn accept_goal(&mut self) -> bool {
        true
    }
    async fn reject_goal(&mut self) {}
}

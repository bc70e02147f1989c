//! coordinator: the dual-agent workflow of DESIGN.md §8 (Li et al. 2022, III-D) as a pure
//! state machine. The RL policy chooses each move, the view recognizer marks candidate poses,
//! and the machine decides when to stop, go back to a candidate or search again.
//!
//! Inputs are [`Event`]s, each with the time it happened (ns, ROS time); outputs are
//! [`Output`]s (a target pose to send, a hold, feedback, the result, diagnostics). Nothing here
//! reads a clock, a topic or a random source it was not given, so a run replays exactly.
//!
//! Units: poses in metres (`world_from_probe`), steps in mm and degrees, times in ns.
//!
//! - [`Machine`]: the state machine (below); its step is `scan_model`'s `HierarchicalStep`.
//! - [`patient`]: the patient as the machine sees it (probe kinematics on a skin).
//! - [`node`]: the node's loop without DDS (messages in, messages and action answers out)
//!   behind an `Io` trait; `main.rs` wires it to the runtime.
//! - [`inproc`]: the machine driven in process over a simulated probe (`rl_policy::dual`).
//! - [`levels`]: counting vertebral levels from the sacrum on sagittal sweeps (beyond the
//!   paper: `sononav evaluate --method rl+asr+dl+lc`).
//! - [`midline`]: finding the spine's midline on a lateral sweep, and so the view's side and
//!   line (beyond the paper: `--method rl+asr+dl+ml`).
//! - [`place`]: standing the probe upright where those sweeps say the view is, turned halfway
//!   to the spine's measured direction, after the search and its checks (beyond the paper:
//!   `--method rl+asr+dl+lc+ml+fp`).
//! - [`checks`]: those three as one chain after a search, the same in process and in the node
//!   (its parameter `checks`: the robot moves for every sweep image).
//!
//! The states × events table ([`Machine::handle`]; `·` = ignored, `d` = dropped with a
//! diagnostic when out of order or malformed; `e` = an answer that overtook its image is kept,
//! bounded, and replayed when that image becomes the decision image):
//!
//! | state \ event    | Goal          | Cancel         | Pose                       | Image                         | Decision / Recognition            | Tick                         | GuardRejected / CouplingLost (`u`: an unreachable target) |
//! |------------------|---------------|----------------|----------------------------|-------------------------------|-----------------------------------|------------------------------|------------------------------|
//! | Idle             | start → AwaitImage (or reject: no/stale input) | · | keep (d) | keep (d) | ·                       | ·                            | ·                            |
//! | Moving           | reject (busy) | hold, canceled → Idle | arrived? → AwaitImage | keep (d)               | kept for its image (e)            | stale → Stalled; not arriving → Holding | `u` (< 20 in a row): the search ends where the probe is; else hold → Holding |
//! | AwaitImage       | reject (busy) | hold, canceled → Idle | keep (d)            | first image stamped after arrival → Deciding (its early answers replayed) | kept for its image (e) | stale → Stalled              | hold → Holding               |
//! | Deciding         | reject (busy) | hold, canceled → Idle | keep (d)            | keep (d)                      | the decision image's? store; both in → step → Moving / Repositioning / GoingToCandidate / result | stale → Stalled; answers late → Holding | hold → Holding |
//! | Repositioning    | reject (busy) | hold, canceled → Idle | arrived? next move, or → AwaitImage (fresh step) | keep (d)       | kept for its image (e)            | stale → Stalled; not arriving → Holding | `u` (< 20 in a row): another reposition; else hold → Holding |
//! | GoingToCandidate | reject (busy) | hold, canceled → Idle | arrived? next waypoint, or note time at the candidate | first image after arrival → result, Idle | kept for its image (e) | stale → Stalled; not arriving → Holding | hold → Holding             |
//! | Stalled          | reject (busy) | hold, canceled → Idle | keep (d)            | keep (d)                      | kept for its image (e)            | fresh and the probe where held → resume (the target again, or a new decision); else after `resume_timeout_s`, or moved → Holding | hold → Holding |
//! | Holding          | start if inputs fresh, else reject | · | keep (d)         | keep (d)                      | ·                                 | inputs fresh again → Idle    | ·                            |
//!
//! A step (DESIGN.md §8): the decision image's recognition adds the pose to the candidates when
//! P(view) > `p_candidate`; the pose enters the convergence history (3 close pairs in the last
//! 30 shrink the step by 1 mm / 1°); at step 0 or the step limit the search ends: the last
//! candidate if any (with the recognizer; a far one is reached back along the search path in
//! moves of at most `max_move_mm` / `max_move_deg`, which the robot's guard accepts), else a
//! random reposition while steps remain, else the result. Without the recognizer (the RL-only
//! rows of Table III) the result is where the step reaches 0 or the limit stops it.
//!
//! A search move the arm cannot reach (impedance_command refuses it as an [`UNREACHABLE`]
//! target: no inverse-kinematics solution, a joint limit, outside the workspace; the robot
//! stays) ends the search where the probe is, as the step limit would: the policy cannot know
//! the arm's reach; an unreachable reposition draws again. After [`MAX_UNREACHABLE`] such
//! refusals in a row, or on one while going to a candidate, it holds.
//!
//! A stall (no image or pose for `stale_s`) holds the probe and waits: when the inputs come
//! back within `resume_timeout_s` with the probe where it was held, the goal goes on (at most
//! `max_resumes` times per goal); otherwise it is aborted with the reason.

pub mod checks;
pub mod inproc;
pub mod levels;
pub mod midline;
pub mod node;
#[cfg(test)]
mod node_checks_tests;
pub mod patient;
pub mod place;
pub mod sweep;
#[cfg(test)]
mod test_images;

use scan_model::{Action, HierarchicalStep, Outcome, Pose, Rng, StdView, StepChange, StepConfig};
use serde::{Deserialize, Serialize};

/// Time in ns (ROS time).
pub type Nanos = i64;

/// How impedance_command's refusals of a target beyond the arm's reach begin, after its node
/// name (`impedance_command: unreachable target: no inverse-kinematics solution: …`).
pub const UNREACHABLE: &str = sononav_msgs::sononav_msgs::ScanStatus::DETAIL_UNREACHABLE;

/// Unreachable targets in a row (a search move, then reposition draws) before the goal ends
/// with a hold: a draw costs no motion, and near the arm's reach many can fail.
pub const MAX_UNREACHABLE: u32 = 20;

const NS: f64 = 1e9;

/// What the coordinator needs of the patient: the probe move of an action (skin following,
/// tilt limit) and a random pose on the patient for repositioning from the probe's pose
/// `from`, as the moves that reach it (the last is the pose; a robot may bound how far one
/// command can go).
pub trait Patient {
    fn apply(&self, pose: &Pose, action: Action, trans_m: f64, rot_rad: f64) -> (Pose, Outcome);
    fn random_pose(&self, from: &Pose, rng: &mut Rng) -> Vec<Pose>;
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The hierarchical step, the RL environment's own ([`StepConfig`]; `max_steps` = the RL
    /// steps per goal when the goal gives none). Flat: `scan.max_steps`, `scan.start_step_mm`, …
    #[serde(flatten)]
    pub step: StepConfig,
    /// Arrival tolerance of a commanded pose.
    pub arrive_mm: f64,
    pub arrive_deg: f64,
    /// A commanded pose not reached within this is a fault (hold).
    pub arrive_timeout_s: f64,
    /// After arrival (and after a goal comes) the decision image is the first one stamped at
    /// least this much later: the probe settles, and the agents hear of a new goal first.
    pub settle_s: f64,
    /// No image or pose within this while active: hold, stale input.
    pub stale_s: f64,
    /// Policy and recognizer must answer a decision image within this.
    pub answer_timeout_s: f64,
    /// A stall of the inputs holds the probe and waits this long for them to come back (the
    /// probe where it was held) before the goal is aborted.
    pub resume_timeout_s: f64,
    /// How many stalls one goal may resume from; the next one aborts it.
    pub max_resumes: u32,
    /// A recognition with P(view) above this makes the pose a candidate.
    pub p_candidate: f64,
    /// Use the view recognizer (the dual-agent method); false = RL only.
    pub use_recognizer: bool,
    /// Seed of the repositioning draws.
    pub seed: u64,
    /// The largest move one target may ask for (below the robot guard's defaults, 80 mm /
    /// 45°). A candidate farther away is reached by retracing the search path: [`retrace`].
    pub max_move_mm: f64,
    pub max_move_deg: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            step: StepConfig::default(),
            arrive_mm: 0.5,
            arrive_deg: 0.5,
            arrive_timeout_s: 3.0,
            settle_s: 0.0,
            // Held within 0.5 s of the last input even with a 50 ms tick.
            stale_s: 0.3,
            answer_timeout_s: 2.0,
            resume_timeout_s: 5.0,
            max_resumes: 3,
            p_candidate: 0.5,
            use_recognizer: true,
            seed: 0,
            max_move_mm: 50.0,
            max_move_deg: 30.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    #[error("coordinator config: {0}")]
    Invalid(String),
    #[error("coordinator config: {0}")]
    Step(#[from] scan_model::step::StepConfigError),
}

impl Config {
    /// The move bound in SI units: (`max_move_mm` in m, `max_move_deg` in rad).
    pub fn max_move(&self) -> (f64, f64) {
        (self.max_move_mm / 1000.0, self.max_move_deg.to_radians())
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: &str| Err(ConfigError::Invalid(m.into()));
        self.step.validate()?;
        if u32::try_from(self.step.max_steps).is_err() {
            return bad("max_steps must fit in 32 bits");
        }
        let pos = [
            self.arrive_mm,
            self.arrive_deg,
            self.arrive_timeout_s,
            self.stale_s,
            self.answer_timeout_s,
            self.resume_timeout_s,
            self.max_move_mm,
            self.max_move_deg,
        ];
        if !pos.iter().all(|v| *v > 0.0 && v.is_finite()) {
            return bad("tolerances, timeouts and max moves must be positive and finite");
        }
        if !(self.settle_s >= 0.0 && self.settle_s < self.arrive_timeout_s) {
            return bad("settle_s in [0, arrive_timeout_s)");
        }
        if !(0.0..1.0).contains(&self.p_candidate) {
            return bad("p_candidate in [0, 1)");
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Idle,
    Moving,
    AwaitImage,
    Deciding,
    Repositioning,
    GoingToCandidate,
    /// Inputs stalled mid-goal: the probe is held; the goal resumes when they come back.
    Stalled,
    Holding,
}

impl State {
    pub const ALL: [State; 8] = [
        State::Idle,
        State::Moving,
        State::AwaitImage,
        State::Deciding,
        State::Repositioning,
        State::GoingToCandidate,
        State::Stalled,
        State::Holding,
    ];
    pub fn is_active(self) -> bool {
        !matches!(self, State::Idle | State::Holding)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Acquire `view` within `max_steps` (0 = the config's).
    Goal {
        view: StdView,
        max_steps: u32,
    },
    Cancel,
    /// A measured probe pose and its stamp.
    Pose {
        stamp: Nanos,
        pose: Pose,
    },
    /// An image was taken at `stamp`.
    Image {
        stamp: Nanos,
    },
    /// The policy's action for the image stamped `stamp`.
    Decision {
        stamp: Nanos,
        action: usize,
    },
    /// The recognizer's P(PSL, PSAP, TSP, background) for the image stamped `stamp`.
    Recognition {
        stamp: Nanos,
        probabilities: [f64; 4],
    },
    /// Time passes.
    Tick,
    /// The robot's guard refused a command. `unreachable`: the target lies beyond the arm's
    /// reach (no inverse-kinematics solution, a joint limit, outside the workspace; the robot
    /// stays where it was), as impedance_command marks it ([`UNREACHABLE`]).
    GuardRejected {
        reason: String,
        unreachable: bool,
    },
    /// Probe-skin coupling lost (confidence collapse, probe off the patient).
    CouplingLost {
        reason: String,
    },
}

impl Event {
    pub const KINDS: [&'static str; 9] =
        ["Goal", "Cancel", "Pose", "Image", "Decision", "Recognition", "Tick", "GuardRejected", "CouplingLost"];
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Goal { .. } => "Goal",
            Event::Cancel => "Cancel",
            Event::Pose { .. } => "Pose",
            Event::Image { .. } => "Image",
            Event::Decision { .. } => "Decision",
            Event::Recognition { .. } => "Recognition",
            Event::Tick => "Tick",
            Event::GuardRejected { .. } => "GuardRejected",
            Event::CouplingLost { .. } => "CouplingLost",
        }
    }
}

/// How a goal ended (the AcquireView result outcomes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome2 {
    Succeeded,
    NoCandidate,
    Aborted,
    Canceled,
    /// The goal was not accepted (busy, no input yet, stale input).
    Rejected,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Finish {
    pub view: StdView,
    pub outcome: Outcome2,
    pub message: String,
    pub final_pose: Pose,
    /// Stamp of the image taken at the final pose (0 when none).
    pub image_stamp: Nanos,
    pub steps: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send this target pose.
    Target(Pose),
    /// Stop motion where the probe is and report why.
    Hold {
        reason: String,
    },
    Feedback {
        step: u32,
        pose: Pose,
        candidates: Vec<Pose>,
    },
    Finished(Finish),
    /// The inputs came back after a stall: the goal goes on (why it had stalled).
    Resumed {
        reason: String,
    },
    /// An input was dropped (out of order, malformed, answer to another image).
    Dropped(String),
}

/// Which input is stale.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
enum Stale {
    #[error("no probe pose for more than {0} s")]
    Pose(f64),
    #[error("no image for more than {0} s")]
    Image(f64),
}

/// The coordinator.
pub struct Machine<P: Patient> {
    cfg: Config,
    patient: P,
    rng: Rng,
    state: State,
    view: StdView,
    max_steps: u32,
    steps: u32,
    step: HierarchicalStep,
    candidates: Vec<Pose>,
    /// The decision poses of this goal in order (the start first), and the last candidate's index.
    path: Vec<Pose>,
    last_candidate: Option<usize>,
    /// Waypoints still to go on the way to the candidate.
    route: std::collections::VecDeque<Pose>,
    /// Last measured pose and when it came.
    pose: Option<(Nanos, Pose)>,
    last_pose_at: Nanos,
    last_image: Option<Nanos>,
    last_image_at: Nanos,
    target: Pose,
    target_sent: Nanos,
    arrived: Option<Nanos>,
    decision_image: Nanos,
    decision_since: Nanos,
    action: Option<usize>,
    recognition: Option<[f64; 4]>,
    /// Answers that came before their image (newest last, bounded).
    early: std::collections::VecDeque<(Nanos, Early)>,
    hold_reason: String,
    /// The state a stall interrupted, when, the pose it held, and the stalls of this goal.
    stalled_from: State,
    stall_since: Nanos,
    stall_pose: Pose,
    resumes: u32,
    /// Search moves beyond the arm's reach in a row.
    unreachable: u32,
}

#[derive(Debug, Clone, Copy)]
enum Early {
    Action(usize),
    Recognition([f64; 4]),
}

/// How many early answers are kept: a second of both agents at 30 Hz.
const EARLY: usize = 64;

fn secs(ns: Nanos) -> f64 {
    ns as f64 / NS
}

impl<P: Patient> Machine<P> {
    pub fn new(cfg: Config, patient: P) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Machine {
            cfg,
            patient,
            rng: Rng::new(cfg.seed ^ 0xc00d),
            state: State::Idle,
            view: StdView::Psl,
            max_steps: cfg.step.max_steps as u32,
            steps: 0,
            step: HierarchicalStep::new(&cfg.step),
            candidates: vec![],
            path: vec![],
            last_candidate: None,
            route: Default::default(),
            pose: None,
            last_pose_at: 0,
            last_image: None,
            last_image_at: 0,
            target: Pose::new(
                scan_model::Mat3::from_columns([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
                [0.0; 3],
            ),
            target_sent: 0,
            arrived: None,
            decision_image: 0,
            decision_since: 0,
            action: None,
            recognition: None,
            early: Default::default(),
            hold_reason: String::new(),
            stalled_from: State::Idle,
            stall_since: 0,
            stall_pose: Pose::new(scan_model::Mat3::IDENTITY, [0.0; 3]),
            resumes: 0,
            unreachable: 0,
        })
    }

    pub fn state(&self) -> State {
        self.state
    }
    pub fn patient(&self) -> &P {
        &self.patient
    }
    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn view(&self) -> StdView {
        self.view
    }
    pub fn steps(&self) -> u32 {
        self.steps
    }
    /// Current step sizes (mm, degrees).
    pub fn step_sizes(&self) -> (f64, f64) {
        self.step.sizes()
    }
    pub fn candidates(&self) -> &[Pose] {
        &self.candidates
    }
    /// The last measured pose.
    pub fn pose(&self) -> Option<Pose> {
        self.pose.map(|p| p.1)
    }
    /// The pose commanded last.
    pub fn target(&self) -> Pose {
        self.target
    }
    /// Stamp of the image the machine waits answers for (Deciding).
    pub fn decision_image(&self) -> Nanos {
        self.decision_image
    }
    /// Why the machine holds (empty unless Holding).
    pub fn hold_reason(&self) -> &str {
        &self.hold_reason
    }

    /// Handles one event that happened at `now`.
    pub fn handle(&mut self, now: Nanos, event: Event) -> Vec<Output> {
        let mut out = vec![];
        match event {
            Event::Goal { view, max_steps } => self.on_goal(now, view, max_steps, &mut out),
            Event::Cancel => {
                if self.state.is_active() {
                    out.push(Output::Hold { reason: "canceled".into() });
                    self.finish(Outcome2::Canceled, "canceled".into(), 0, &mut out);
                }
            }
            Event::Pose { stamp, pose } => self.on_pose(now, stamp, pose, &mut out),
            Event::Image { stamp } => self.on_image(now, stamp, &mut out),
            Event::Decision { stamp, action } => {
                if self.state.is_active() && self.state != State::Deciding {
                    // The answer can overtake its image: kept until the image comes.
                    self.keep_early(stamp, Early::Action(action));
                } else if self.state == State::Deciding {
                    if stamp != self.decision_image {
                        out.push(Output::Dropped(format!(
                            "decision for image {} s, waiting for {} s",
                            secs(stamp),
                            secs(self.decision_image)
                        )));
                    } else if Action::from_index(action).is_none() {
                        out.push(Output::Dropped(format!("decision with action {action} (0…9)")));
                    } else {
                        self.action = Some(action);
                        self.try_step(now, &mut out);
                    }
                }
            }
            Event::Recognition { stamp, probabilities } => {
                if self.state.is_active() && self.state != State::Deciding {
                    self.keep_early(stamp, Early::Recognition(probabilities));
                } else if self.state == State::Deciding {
                    if stamp != self.decision_image {
                        out.push(Output::Dropped(format!(
                            "recognition for image {} s, waiting for {} s",
                            secs(stamp),
                            secs(self.decision_image)
                        )));
                    } else if !probabilities.iter().all(|p| p.is_finite()) {
                        out.push(Output::Dropped("recognition with non-finite probabilities".into()));
                    } else {
                        self.recognition = Some(probabilities);
                        self.try_step(now, &mut out);
                    }
                }
            }
            Event::Tick => self.on_tick(now, &mut out),
            Event::GuardRejected { reason, unreachable } => {
                if unreachable
                    && matches!(self.state, State::Moving | State::Repositioning)
                    && self.arrived.is_none()
                    && self.unreachable < MAX_UNREACHABLE
                {
                    // The arm cannot go there and stays: the policy cannot know the arm's
                    // reach, so the search ends where it is (a reposition draws anew).
                    self.unreachable += 1;
                    out.push(Output::Dropped(format!("target beyond the arm's reach: {reason}")));
                    let at = self.pose().unwrap_or(self.target);
                    self.end_of_search(now, at, false, "the arm could not reach the next pose", &mut out);
                } else if self.state.is_active() {
                    self.hold(format!("guard rejected a command: {reason}"), &mut out);
                }
            }
            Event::CouplingLost { reason } => {
                if self.state.is_active() {
                    self.hold(format!("probe coupling lost: {reason}"), &mut out);
                }
            }
        }
        out
    }

    fn inputs_fresh(&self, now: Nanos) -> Result<(), Stale> {
        let limit = (self.cfg.stale_s * NS) as Nanos;
        if self.pose.is_none() || now - self.last_pose_at > limit {
            return Err(Stale::Pose(self.cfg.stale_s));
        }
        if self.last_image.is_none() || now - self.last_image_at > limit {
            return Err(Stale::Image(self.cfg.stale_s));
        }
        Ok(())
    }

    fn on_goal(&mut self, now: Nanos, view: StdView, max_steps: u32, out: &mut Vec<Output>) {
        let reject = |m: &mut Self, msg: String, out: &mut Vec<Output>| {
            let pose = m.pose().unwrap_or(m.target);
            out.push(Output::Finished(Finish {
                view,
                outcome: Outcome2::Rejected,
                message: msg,
                final_pose: pose,
                image_stamp: 0,
                steps: 0,
            }));
        };
        if self.state.is_active() {
            return reject(self, format!("busy with {}", self.view.name()), out);
        }
        if let Err(e) = self.inputs_fresh(now) {
            return reject(self, format!("cannot start: {e}"), out);
        }
        self.view = view;
        self.max_steps = if max_steps == 0 { self.cfg.step.max_steps as u32 } else { max_steps };
        self.steps = 0;
        self.candidates.clear();
        self.path.clear();
        self.last_candidate = None;
        self.route.clear();
        self.early.clear();
        self.hold_reason.clear();
        self.resumes = 0;
        self.unreachable = 0;
        self.fresh_search();
        let pose = self.pose().expect("fresh inputs");
        self.target = pose;
        self.path.push(pose);
        self.step.note(&pose);
        // The first decision is on the first image taken after the goal came.
        self.arrived = Some(now + self.settle());
        self.state = State::AwaitImage;
    }

    fn keep_early(&mut self, stamp: Nanos, a: Early) {
        if self.early.len() == EARLY {
            self.early.pop_front();
        }
        self.early.push_back((stamp, a));
    }

    fn settle(&self) -> Nanos {
        (self.cfg.settle_s * NS) as Nanos
    }

    fn fresh_search(&mut self) {
        self.step.restart();
    }

    fn on_pose(&mut self, now: Nanos, stamp: Nanos, pose: Pose, out: &mut Vec<Output>) {
        if !pose.is_finite() {
            out.push(Output::Dropped("probe pose with NaN or infinite values".into()));
            return;
        }
        if let Some((last, _)) = self.pose
            && stamp < last
        {
            out.push(Output::Dropped(format!("probe pose stamped {} s, older than {} s", secs(stamp), secs(last))));
            return;
        }
        self.pose = Some((stamp, pose));
        self.last_pose_at = now;
        if matches!(self.state, State::Moving | State::Repositioning | State::GoingToCandidate)
            && self.arrived.is_none()
        {
            let (d, t) = pose.distance(&self.target);
            if d * 1000.0 <= self.cfg.arrive_mm && t.to_degrees() <= self.cfg.arrive_deg {
                if matches!(self.state, State::GoingToCandidate | State::Repositioning)
                    && let Some(next) = self.route.pop_front()
                {
                    return self.send(now, next, self.state, out);
                }
                self.arrived = Some(stamp + self.settle());
                self.unreachable = 0;
                match self.state {
                    State::Repositioning => {
                        self.fresh_search();
                        self.step.note(&pose);
                        self.state = State::AwaitImage;
                    }
                    State::Moving => self.state = State::AwaitImage,
                    _ => {}
                }
            }
        }
    }

    fn on_image(&mut self, now: Nanos, stamp: Nanos, out: &mut Vec<Output>) {
        if let Some(last) = self.last_image
            && stamp <= last
        {
            out.push(Output::Dropped(format!("image stamped {} s, not after {} s", secs(stamp), secs(last))));
            return;
        }
        self.last_image = Some(stamp);
        self.last_image_at = now;
        let Some(arrived) = self.arrived else { return };
        if stamp < arrived {
            return;
        }
        match self.state {
            State::AwaitImage => {
                self.decision_image = stamp;
                self.decision_since = now;
                self.action = None;
                self.recognition = None;
                self.state = State::Deciding;
                // Answers to this image that overtook it, checked as if they came now.
                let early: Vec<Early> = self.early.iter().filter(|(s, _)| *s == stamp).map(|(_, a)| *a).collect();
                self.early.clear();
                for a in early {
                    let e = match a {
                        Early::Action(action) => Event::Decision { stamp, action },
                        Early::Recognition(probabilities) => Event::Recognition { stamp, probabilities },
                    };
                    out.extend(self.handle(now, e));
                }
            }
            State::GoingToCandidate => {
                let msg =
                    format!("{} acquired at the last of {} candidate(s)", self.view.name(), self.candidates.len());
                self.finish(Outcome2::Succeeded, msg, stamp, out);
            }
            _ => {}
        }
    }

    fn on_tick(&mut self, now: Nanos, out: &mut Vec<Output>) {
        match self.state {
            State::Idle => {}
            State::Holding => {
                if self.inputs_fresh(now).is_ok() {
                    self.hold_reason.clear();
                    self.state = State::Idle;
                }
            }
            State::Stalled => self.on_stalled_tick(now, out),
            _ => {
                if let Err(e) = self.inputs_fresh(now) {
                    return self.stall(now, format!("stale input: {e}"), out);
                }
                let moving = matches!(self.state, State::Moving | State::Repositioning | State::GoingToCandidate);
                if moving && self.arrived.is_none() && secs(now - self.target_sent) > self.cfg.arrive_timeout_s {
                    return self.hold(
                        format!("the probe did not reach its target within {} s", self.cfg.arrive_timeout_s),
                        out,
                    );
                }
                if self.state == State::Deciding && secs(now - self.decision_since) > self.cfg.answer_timeout_s {
                    let missing = match (self.action.is_some(), self.recognition.is_some() || !self.cfg.use_recognizer)
                    {
                        (false, false) => "policy and recognizer",
                        (false, true) => "policy",
                        _ => "recognizer",
                    };
                    self.hold(format!("no answer from the {missing} within {} s", self.cfg.answer_timeout_s), out);
                }
            }
        }
    }

    /// Stale inputs mid-goal: hold the probe and wait for them (up to `max_resumes` times).
    fn stall(&mut self, now: Nanos, reason: String, out: &mut Vec<Output>) {
        if self.resumes >= self.cfg.max_resumes {
            return self.hold(format!("{reason} (after {} resumed stalls)", self.resumes), out);
        }
        let Some(pose) = self.pose() else { return self.hold(reason, out) };
        out.push(Output::Hold { reason: format!("{reason}; waiting up to {} s for it", self.cfg.resume_timeout_s) });
        self.stalled_from = self.state;
        self.stall_since = now;
        self.stall_pose = pose;
        self.hold_reason = reason;
        self.state = State::Stalled;
    }

    fn on_stalled_tick(&mut self, now: Nanos, out: &mut Vec<Output>) {
        if self.inputs_fresh(now).is_err() {
            if secs(now - self.stall_since) > self.cfg.resume_timeout_s {
                let reason = format!("{} for more than {} s", self.hold_reason, self.cfg.resume_timeout_s);
                self.hold(reason, out);
            }
            return;
        }
        let pose = self.pose().expect("fresh inputs");
        let (d, th) = pose.distance(&self.stall_pose);
        // The probe must be where it was held (the arrival tolerance, ×4 for the hold's settling).
        if d * 1000.0 > 4.0 * self.cfg.arrive_mm || th.to_degrees() > 4.0 * self.cfg.arrive_deg {
            let reason = format!("the probe moved {:.1} mm / {:.1}° while held", d * 1000.0, th.to_degrees());
            return self.hold(reason, out);
        }
        self.resumes += 1;
        out.push(Output::Resumed { reason: std::mem::take(&mut self.hold_reason) });
        match self.stalled_from {
            // On the way somewhere: go on there.
            s @ (State::Moving | State::Repositioning | State::GoingToCandidate) => {
                let t = self.target;
                self.send(now, t, s, out);
            }
            // Waiting for or deciding on an image: decide again on the next one.
            _ => {
                self.target = pose;
                self.arrived = Some(now + self.settle());
                self.action = None;
                self.recognition = None;
                self.early.clear();
                self.state = State::AwaitImage;
            }
        }
    }

    fn hold(&mut self, reason: String, out: &mut Vec<Output>) {
        out.push(Output::Hold { reason: reason.clone() });
        self.finish(Outcome2::Aborted, reason.clone(), 0, out);
        self.hold_reason = reason;
        self.state = State::Holding;
    }

    fn send(&mut self, now: Nanos, target: Pose, state: State, out: &mut Vec<Output>) {
        self.target = target;
        self.target_sent = now;
        self.arrived = None;
        self.state = state;
        out.push(Output::Target(target));
    }

    fn finish(&mut self, outcome: Outcome2, message: String, image_stamp: Nanos, out: &mut Vec<Output>) {
        let pose = self.pose().unwrap_or(self.target);
        self.finish_at(pose, outcome, message, image_stamp, out)
    }

    fn finish_at(&mut self, pose: Pose, outcome: Outcome2, message: String, image_stamp: Nanos, out: &mut Vec<Output>) {
        out.push(Output::Finished(Finish {
            view: self.view,
            outcome,
            message,
            final_pose: pose,
            image_stamp,
            steps: self.steps,
        }));
        self.state = State::Idle;
    }

    fn try_step(&mut self, now: Nanos, out: &mut Vec<Output>) {
        let Some(action) = self.action else { return };
        if self.cfg.use_recognizer && self.recognition.is_none() {
            return;
        }
        let pose = self.pose().expect("a pose before any decision");
        self.steps += 1;
        self.path.push(pose);
        if let Some(p) = self.recognition
            && p[self.view as usize] > self.cfg.p_candidate
        {
            self.candidates.push(pose);
            self.last_candidate = Some(self.path.len() - 1);
        }
        out.push(Output::Feedback { step: self.steps, pose, candidates: self.candidates.clone() });
        let (ds, ts) = self.step.si();
        let (next, _) = self.patient.apply(&pose, Action::from_index(action).expect("checked"), ds, ts);
        // The hierarchical step, as the environment counts it: the pose reached enters the history.
        let step_zero = self.step.reached(&next) == StepChange::Zero;
        if !step_zero && self.steps < self.max_steps {
            return self.send(now, next, State::Moving, out);
        }
        // The search ends here; the probe stays at (or goes to) `next` first for the RL rows.
        let why = if step_zero { "the step reached 0" } else { "the step limit" };
        self.end_of_search(now, next, step_zero, why, out);
    }

    fn end_of_search(&mut self, now: Nanos, reached: Pose, step_zero: bool, why: &str, out: &mut Vec<Output>) {
        if !self.cfg.use_recognizer {
            // RL only: the result is where the RL agent stopped.
            let outcome = if step_zero { Outcome2::Succeeded } else { Outcome2::NoCandidate };
            out.push(Output::Target(reached));
            self.target = reached;
            return self.finish_at(reached, outcome, format!("RL stopped: {why}"), self.decision_image, out);
        }
        if let Some(i) = self.last_candidate {
            let from = self.pose().expect("a pose before any decision");
            let (max_m, max_rad) = self.cfg.max_move();
            self.route = retrace(&from, &self.path[i..], max_m, max_rad).into();
            let first = self.route.pop_front().expect("retrace ends at the candidate");
            return self.send(now, first, State::GoingToCandidate, out);
        }
        if self.steps < self.max_steps {
            // From where the probe is: the moves start there.
            let from = self.pose().unwrap_or(reached);
            self.route = self.patient.random_pose(&from, &mut self.rng).into();
            let first = self.route.pop_front().unwrap_or(reached);
            return self.send(now, first, State::Repositioning, out);
        }
        let msg = format!("no {} candidate within {} steps", self.view.name(), self.max_steps);
        self.finish(Outcome2::NoCandidate, msg, self.decision_image, out);
    }
}

/// Waypoints from `from` back along `path` (poses the probe reached in order, `from` near the
/// last) to `path[0]`, which is the last waypoint. Each hop goes as far back as it can within
/// `max_m` / `max_rad`, so loops in the path are cut short; where no earlier pose is within
/// reach, it steps to the previous pose of the path, a move the robot made once already.
pub fn retrace(from: &Pose, path: &[Pose], max_m: f64, max_rad: f64) -> Vec<Pose> {
    let within = |a: &Pose, b: &Pose| {
        let (d, t) = a.distance(b);
        d <= max_m && t <= max_rad
    };
    let mut out = vec![];
    let (mut at, mut j) = (*from, path.len());
    while j > 0 {
        let k = (0..j).find(|&k| within(&at, &path[k])).unwrap_or(j - 1);
        let (d, t) = at.distance(&path[k]);
        // Already there (the search ended on that pose): no zero move, but always a last one.
        if k == 0 || d > 1e-12 || t > 1e-12 {
            out.push(path[k]);
        }
        (at, j) = (path[k], k);
    }
    out
}

#[cfg(test)]
mod tests;

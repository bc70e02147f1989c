//! The coordinator core driven in process (no DDS): a simulated probe that reaches each target
//! before the next image, images every 33 ms (30 Hz), and the two agents called on each
//! decision image. The same [`Machine`] runs behind the `coordinator` node; here it serves
//! `sononav evaluate --method rl+dl|rl+asr+dl` and the tests.

use crate::{Event, Finish, Machine, Nanos, Output, Patient, State};
use scan_model::{Pose, StdView};

/// Why an in-process goal gave no episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error("goal refused: {0}")]
    Refused(String),
    #[error("no result within {0} frames")]
    NoResult(usize),
}

/// What the runner needs of a simulated probe.
pub trait SimProbe {
    /// Moves the probe to `pose` (the robot's job; skin following included) and images there.
    fn move_to(&mut self, pose: &Pose);
    fn pose(&self) -> Pose;
    /// False when the probe no longer images the patient.
    fn coupled(&self) -> bool;
}

/// One acquisition, with what a figure needs.
#[derive(Debug, Clone)]
pub struct Episode {
    pub finish: Finish,
    /// Probe poses at each decision, in order (repositioning jumps included).
    pub trajectory: Vec<Pose>,
    /// Where the first search ended (the RL agent's own stop).
    pub rl_stop: Option<Pose>,
    pub candidates: Vec<Pose>,
    pub repositions: u32,
}

const FRAME: Nanos = 33_333_333;

fn finished<P: Patient>(mut ep: Episode, m: &Machine<P>, f: Finish) -> Episode {
    ep.candidates = m.candidates().to_vec();
    ep.finish = f;
    ep
}

/// Runs one goal for `view` from the probe's present pose. `decide` answers a decision image
/// with an action (0…9); `recognize` with P(PSL, PSAP, TSP, background) (not called when the
/// machine runs without the recognizer). Errors when the goal is refused.
pub fn run<P: Patient, S: SimProbe>(
    m: &mut Machine<P>,
    sim: &mut S,
    view: StdView,
    max_steps: u32,
    mut decide: impl FnMut(&mut S) -> usize,
    mut recognize: impl FnMut(&mut S) -> [f64; 4],
) -> Result<Episode, RunError> {
    let mut now: Nanos = 1_000_000_000;
    let mut ep = Episode {
        finish: Finish {
            view,
            outcome: crate::Outcome2::Aborted,
            message: String::new(),
            final_pose: sim.pose(),
            image_stamp: 0,
            steps: 0,
        },
        trajectory: vec![],
        rl_stop: None,
        candidates: vec![],
        repositions: 0,
    };
    let use_rec = m.config().use_recognizer;
    let handle = |m: &mut Machine<P>, sim: &mut S, now: Nanos, e: Event, ep: &mut Episode| -> Option<Finish> {
        let before = m.state();
        let mut done = None;
        for o in m.handle(now, e) {
            match o {
                Output::Target(p) => sim.move_to(&p),
                Output::Finished(f) => done = Some(f),
                Output::Feedback { pose, .. } => ep.trajectory.push(pose),
                Output::Hold { .. } | Output::Resumed { .. } | Output::Dropped(_) => {}
            }
        }
        let after = m.state();
        if before != after && matches!(after, State::Repositioning | State::GoingToCandidate) {
            if ep.rl_stop.is_none() {
                ep.rl_stop = m.pose();
            }
            if after == State::Repositioning {
                ep.repositions += 1;
            }
        }
        done
    };
    handle(m, sim, now, Event::Pose { stamp: now, pose: sim.pose() }, &mut ep);
    handle(m, sim, now, Event::Image { stamp: now }, &mut ep);
    now += 1_000_000;
    if let Some(f) = handle(m, sim, now, Event::Goal { view, max_steps }, &mut ep) {
        return Err(RunError::Refused(f.message));
    }
    // Each frame: pose, image, the agents' answers, a tick. Bounded: every step takes a few frames.
    let limit = 40 * (max_steps.max(m.config().step.max_steps as u32) as usize + 10);
    for _ in 0..limit {
        now += FRAME;
        let mut events = vec![(now, Event::Pose { stamp: now, pose: sim.pose() }), (now, Event::Image { stamp: now })];
        if !sim.coupled() {
            events.push((now, Event::CouplingLost { reason: "fewer than 30 % non-zero pixels".into() }));
        }
        for (t, e) in events {
            if let Some(f) = handle(m, sim, t, e, &mut ep) {
                return Ok(finished(ep, m, f));
            }
        }
        let mut later = vec![];
        if m.state() == State::Deciding && m.decision_image() == now {
            later.push((now + 2_000_000, Event::Decision { stamp: now, action: decide(sim) }));
            if use_rec {
                later.push((now + 2_000_000, Event::Recognition { stamp: now, probabilities: recognize(sim) }));
            }
        }
        later.push((now + 5_000_000, Event::Tick));
        for (t, e) in later {
            if let Some(f) = handle(m, sim, t, e, &mut ep) {
                return Ok(finished(ep, m, f));
            }
        }
    }
    Err(RunError::NoResult(limit))
}

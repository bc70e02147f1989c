//! The dual-agent method in process: the coordinator core (the same state machine as the
//! `coordinator` node) over the navigation environment, the policy deciding and the view
//! recognizer marking candidates on each decision image. Serves `sononav evaluate
//! --method rl+dl|rl+asr+dl`.

use coordinator::inproc::{Episode, SimProbe, run};
use coordinator::{Config, Machine, Patient};
use rl_policy::env::{EnvConfig, NavEnv};
use rl_policy::evaluate::{Case, protocol};
use sim_probe::noise::Rng;
use sim_probe::{Action, Outcome, Phantom, Pose, ProbeKinematics, StdView};

/// The patient as the coordinator sees it: the probe kinematics and the volume's extent.
pub struct EnvPatient {
    kin: ProbeKinematics,
    bounds: ([f64; 2], [f64; 2]),
}

impl EnvPatient {
    pub fn of(env: &NavEnv) -> EnvPatient {
        EnvPatient { kin: env.kin.clone(), bounds: env.bounds() }
    }
    pub fn of_phantom(ph: &Phantom) -> EnvPatient {
        EnvPatient { kin: ProbeKinematics::new(ph.skin.clone()), bounds: ph.skin.bounds() }
    }
}

impl Patient for EnvPatient {
    fn apply(&self, pose: &Pose, action: Action, trans_m: f64, rot_rad: f64) -> (Pose, Outcome) {
        self.kin.apply(pose, action, trans_m, rot_rad)
    }
    fn random_pose(&self, _from: &Pose, rng: &mut Rng) -> Pose {
        self.kin.random_upright(self.bounds, rng)
    }
}

/// The environment as a simulated probe; `obs` is the policy's frame stack.
pub struct EnvProbe<'a> {
    pub env: &'a mut NavEnv,
    pub obs: Vec<u8>,
}

impl SimProbe for EnvProbe<'_> {
    fn move_to(&mut self, pose: &Pose) {
        self.obs = self.env.teleport(pose);
    }
    fn pose(&self) -> Pose {
        self.env.pose()
    }
    fn coupled(&self) -> bool {
        sim_probe::imaging::nonzero_fraction(self.env.image()) >= self.env.cfg.min_nonzero
    }
}

/// One acquisition from `start`.
pub fn episode(
    env: &mut NavEnv,
    start: Pose,
    cfg: Config,
    view: StdView,
    policy: &mut dyn FnMut(&[u8]) -> usize,
    recognizer: &mut dyn FnMut(&[u8]) -> [f64; 4],
) -> Result<Episode, String> {
    let patient = EnvPatient::of(env);
    let mut m = Machine::new(cfg, patient).map_err(|e| e.to_string())?;
    let obs = env.reset_at(start);
    let mut probe = EnvProbe { env, obs };
    // The decision is what the next observation's previous-action byte names (for a policy
    // that reads it): the robot then moves by pose, which carries no action.
    let decide = |p: &mut EnvProbe| {
        let a = policy(&p.obs);
        p.env.set_prev_action(sim_probe::Action::from_index(a));
        a
    };
    run(&mut m, &mut probe, view, cfg.max_steps, decide, |p| recognizer(p.env.image()))
}

/// The two agents: observation → action, and image → P(PSL, PSAP, TSP, background).
pub struct Agents<'a> {
    pub policy: &'a mut dyn FnMut(&[u8]) -> usize,
    pub recognizer: &'a mut dyn FnMut(&[u8]) -> [f64; 4],
}

/// The Table III protocol through the coordinator: the same starts and scoring as
/// [`rl_policy::evaluate::evaluate_view`].
pub fn evaluate_view(
    phantoms: &[Phantom],
    view: StdView,
    env_cfg: EnvConfig,
    cfg: Config,
    starts: impl Into<rl_policy::evaluate::Starts>,
    seed: u64,
    agents: &mut Agents,
) -> Result<Vec<Case>, String> {
    let cfg = Config { max_steps: env_cfg.max_steps as u32, ..cfg };
    protocol(phantoms, view, env_cfg, starts, seed, |env, start, _| {
        let ep = episode(env, start, cfg, view, agents.policy, agents.recognizer)?;
        env.teleport(&ep.finish.final_pose);
        Ok((ep.finish.steps as usize, vec![]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_probe::{PhantomSize, PhantomSpec};

    /// Without the recognizer the coordinator must reproduce the environment's own episode
    /// (same hierarchical step, convergence, limit and off-patient end) for the same actions.
    #[test]
    fn rl_only_through_the_coordinator_equals_the_environment_episode() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let env_cfg = EnvConfig { asr: false, stop_at_goal: false, obs_size: 30, ..Default::default() };
        let cfg = Config { use_recognizer: false, max_steps: env_cfg.max_steps as u32, ..Default::default() };
        let mut env = NavEnv::new(&ph, StdView::Psap, env_cfg).unwrap();
        let mut starts = Rng::new(4);
        let mut ends = std::collections::BTreeMap::<String, usize>::new();
        for k in 0..8u64 {
            let start = env.random_start(&mut starts);
            // Actions drawn from the observation's bytes and a counter: the same sequence on
            // both paths as long as the observations agree.
            let pick = |obs: &[u8], n: &mut u64| {
                *n += 1;
                let h = obs.iter().step_by(7).fold(*n ^ k, |h, &b| h.wrapping_mul(31).wrapping_add(b as u64));
                (h % 10) as usize
            };
            let mut n = 0;
            let mut obs = env.reset_at(start);
            let (pose, steps, end) = loop {
                let (o, info) = env.step(Action::from_index(pick(&obs, &mut n)).unwrap());
                obs = o;
                if let Some(e) = info.end {
                    break (env.pose(), env.steps(), e);
                }
            };
            *ends.entry(format!("{end:?}")).or_default() += 1;
            let mut n2 = 0;
            let mut policy = |o: &[u8]| pick(o, &mut n2);
            let mut never = |_: &[u8]| -> [f64; 4] { unreachable!("no recognizer") };
            let ep = episode(&mut env, start, cfg, StdView::Psap, &mut policy, &mut never).unwrap();
            assert_eq!(ep.finish.steps as usize, steps, "start {k}: steps ({end:?})");
            let (d, t) = ep.finish.final_pose.distance(&pose);
            assert!(d < 1e-9 && t < 1e-9, "start {k}: final pose differs by {d} m, {t} rad ({end:?})");
        }
        eprintln!("episode ends: {ends:?}");
    }
}

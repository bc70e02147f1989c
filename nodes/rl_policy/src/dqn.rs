//! DQN training of SonoQNet (DESIGN.md §5, paper III-B.2): experience replay, a target
//! network, a supervised pre-training phase on experience of the supervised policy, ε-greedy
//! self-play, a stepped learning-rate schedule, checkpoints with resume, a progress bar, a CSV
//! log and PNG curves.

use crate::ckpt::{CkptError, Reader, Writer};
use crate::env::{EnvConfig, FRAMES, MAX_PREV_ACTIONS, NavEnv, split_observation};
use crate::replay::{Aggregate, Prevs, Replay};
use crate::sonoqnet::{FrozenQNet, NetConfig, SonoQNet, prev_onehot, side_input, to_inputs};
use scan_model::Rng;
use serde::{Deserialize, Serialize};
use sim_probe::{Action, Phantom, StdView};
use std::io::Write;
use std::path::Path;
use tch::{Device, Tensor, nn};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnConfig {
    pub net: NetConfig,
    pub env: EnvConfig,
    pub replay: usize,
    pub batch: usize,
    /// One update every this many interaction steps.
    pub update_every: usize,
    /// Target network refresh, in updates.
    pub target_every: usize,
    pub gamma: f64,
    /// Updates on experience of the supervised policy, at `supervised_lr`.
    pub supervised_updates: usize,
    pub supervised_lr: f64,
    /// Updates on self-generated experience.
    pub updates: usize,
    pub eps_start: f64,
    pub eps_end: f64,
    /// Interaction steps of the self-generated phase over which ε falls linearly.
    pub eps_steps: usize,
    /// Self-generated phase: (first update, lr) pieces.
    pub lr_schedule: Vec<(usize, f64)>,
    /// Weight of the large-margin term (DQfD, Hester et al. 2018) that pulls the greedy action
    /// towards the supervised policy's: w · (max_a [Q(s,a) + m·1(a ≠ a_E)] − Q(s,a_E)).
    /// 0 = plain DQN (the paper).
    #[serde(default)]
    pub margin_weight: f64,
    #[serde(default)]
    pub margin: f64,
    /// For a `prev_action` net: the fraction of a batch whose previous action the online net
    /// does not see in an update (dropout against copying the last action; targets see it).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub prev_dropout: f64,
    /// Above this orientation error (°) the training's supervised labels always turn RZ+
    /// ([`NavEnv::supervised_action_turning`]); 0 = the supervised policy throughout (the paper).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_above_deg: f64,
    /// Capacity of the aggregated expert states (DAgger): a reservoir sample of every state
    /// the run visited, labelled with the supervised policy's action, never forgotten.
    /// 0 = none (the paper).
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub aggregate: usize,
    /// Weight of the large-margin term (margin `margin`) on a batch of the aggregated states.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub aggregate_weight: f64,
    /// DAgger's roll-in in the supervised phase: from update `dagger_from` on, each step is
    /// taken by the learned net's greedy action with this probability (else the supervised
    /// policy's), so that the labels reach the states the net itself drives into (its
    /// runaways), without ε's random steps or the TD-only phase. Labels are always the
    /// supervised policy's. 0 = the supervised policy acts throughout (the paper).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dagger: f64,
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub dagger_from: usize,
    /// Training volumes used (of the benchmark's 25).
    pub volumes: usize,
    /// Further training subjects beyond the paper's 14, one volume each
    /// (`sim_probe::benchmark::Split::Extra`), trained on beside `volumes`; a departure from
    /// the paper's data for policies that carry to unseen subjects (0 = the paper's).
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub extra_subjects: usize,
    /// Episodes run side by side, each on a volume of its own (≤ `volumes`); their steps
    /// alternate with the updates as one stream, and with the exact shadow map their maps
    /// are computed in one batch ([`crate::env::BatchStepper`]). 1 = the paper's single
    /// episode.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub envs: usize,
    pub seed: u64,
    /// Log and checkpoint period, in updates.
    pub log_every: usize,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero_usize(x: &usize) -> bool {
    *x == 0
}

fn one() -> usize {
    1
}

fn is_one(x: &usize) -> bool {
    *x == 1
}

impl DqnConfig {
    /// The paper's numbers (a GPU job: 2.1 M interaction steps at 150 × 150).
    pub fn paper(asr: bool) -> DqnConfig {
        DqnConfig {
            net: NetConfig::paper(),
            env: EnvConfig { asr, ..Default::default() },
            replay: 100_000,
            batch: 32,
            update_every: 10,
            target_every: 1000,
            gamma: 0.9,
            supervised_updates: 10_000,
            supervised_lr: 0.01,
            updates: 200_000,
            eps_start: 0.5,
            eps_end: 0.1,
            eps_steps: 100_000,
            lr_schedule: vec![(0, 0.01), (40_000, 1e-3), (80_000, 5e-4), (110_000, 1e-4)],
            margin_weight: 0.0,
            margin: 0.0,
            prev_dropout: 0.0,
            turn_above_deg: 0.0,
            aggregate: 0,
            aggregate_weight: 0.0,
            dagger: 0.0,
            dagger_from: 0,
            volumes: 25,
            extra_subjects: 0,
            envs: 1,
            seed: 0,
            log_every: 1000,
        }
    }

    /// Smaller images (75 × 75), a net of half the width and the reduced-accuracy confidence
    /// map, so that it trains on CPU cores: all 25 training volumes, 2 000 supervised and
    /// 50 000 self-generated updates (a run of many hours, resumed across days), and the
    /// supervised policy's labels on every state the run visits kept for the whole run
    /// (`aggregate`, DAgger) beside the TD loss, and fixed-turn labels above 45° of
    /// orientation error (`turn_above_deg`). Departs from the paper there; see
    /// models/rl_policy/README.md.
    pub fn cpu(asr: bool) -> DqnConfig {
        DqnConfig {
            updates: 50_000,
            eps_steps: 40_000,
            lr_schedule: vec![(0, 1e-3), (20_000, 5e-4), (40_000, 1e-4)],
            // The FIFO replay forgets the supervised phase within ~7 000 updates, and with it
            // what the expert taught; the reservoir keeps a uniform sample of all of it.
            aggregate: 20_000,
            aggregate_weight: 1.0,
            // Without it the v2 runs oscillate RZ+/RZ− far from the view's orientation
            // (93 % rotations at update 5 000, as v1's PSL did): one way round, as v1's PSL.
            turn_above_deg: 45.0,
            volumes: 25,
            extra_subjects: 0,
            log_every: 500,
            ..DqnConfig::cpu_v1(asr)
        }
    }

    /// The `cpu` preset the v1 policies were trained with (2026-12): 10 of the 25 training
    /// volumes, 8 000 updates, no aggregated expert states.
    pub fn cpu_v1(asr: bool) -> DqnConfig {
        DqnConfig {
            net: NetConfig { input: 75, width: 8, coord: false, prev_action: false, prev_actions: 1, heading: false },
            env: EnvConfig { asr, obs_size: 75, confidence_downsample: 2, ..Default::default() },
            replay: 30_000,
            batch: 32,
            update_every: 4,
            target_every: 500,
            gamma: 0.9,
            supervised_updates: 2_000,
            supervised_lr: 1e-3,
            updates: 6_000,
            eps_start: 0.3,
            eps_end: 0.05,
            eps_steps: 8_000,
            lr_schedule: vec![(0, 1e-3), (3_000, 5e-4), (5_000, 1e-4)],
            // Plain DQN forgot the pre-training here: after 1500 self-generated updates the
            // ε-greedy final distance had grown from 0.7 to 45 mm. The margin term (and less
            // exploration, so that the policy's own states get the supervised labels) keeps it.
            margin_weight: 2.0,
            margin: 0.8,
            prev_dropout: 0.0,
            turn_above_deg: 0.0,
            aggregate: 0,
            aggregate_weight: 0.0,
            dagger: 0.0,
            dagger_from: 0,
            volumes: 10,
            extra_subjects: 0,
            envs: 1,
            seed: 0,
            log_every: 250,
        }
    }

    pub fn validate(&self) -> Result<(), crate::Error> {
        self.net.validate()?;
        self.env.validate()?;
        if self.net.input != self.env.obs_size {
            return Err(crate::Error::Config(format!(
                "net input {} ≠ observation size {}",
                self.net.input, self.env.obs_size
            )));
        }
        if self.net.prev_action != self.env.prev_action || self.net.prev_actions != self.env.prev_actions {
            return Err(crate::Error::Config("net.prev_action(s) and env.prev_action(s) must agree".into()));
        }
        if self.net.heading != self.env.heading {
            return Err(crate::Error::Config("net.heading and env.heading must agree".into()));
        }
        if self.replay < self.batch || self.batch == 0 || self.update_every == 0 || self.target_every == 0 {
            return Err(crate::Error::Config("replay ≥ batch ≥ 1, update_every ≥ 1, target_every ≥ 1".into()));
        }
        if self.margin_weight.is_nan() || self.margin.is_nan() || self.margin_weight < 0.0 || self.margin < 0.0 {
            return Err(crate::Error::Config("margin_weight and margin must be ≥ 0".into()));
        }
        if !(0.0..=1.0).contains(&self.prev_dropout) || (self.prev_dropout > 0.0 && !self.net.prev_action) {
            return Err(crate::Error::Config("prev_dropout must be in [0, 1], and only for a prev_action net".into()));
        }
        if !(self.aggregate_weight >= 0.0 && self.aggregate_weight.is_finite())
            || (self.aggregate_weight > 0.0) != (self.aggregate > 0)
        {
            return Err(crate::Error::Config(
                "aggregate_weight must be ≥ 0, and > 0 exactly where aggregate > 0".into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.dagger) || (self.dagger > 0.0 && self.dagger_from >= self.supervised_updates) {
            return Err(crate::Error::Config(
                "dagger must be in [0, 1], and where > 0 dagger_from must fall inside the supervised phase".into(),
            ));
        }
        if !(0.0..180.0).contains(&self.turn_above_deg) {
            return Err(crate::Error::Config("turn_above_deg must be in [0, 180)".into()));
        }
        if !(0.0..1.0).contains(&self.gamma) || self.lr_schedule.is_empty() || self.volumes == 0 || self.log_every == 0
        {
            return Err(crate::Error::Config(
                "gamma in [0, 1), a non-empty lr schedule, volumes ≥ 1, log_every ≥ 1".into(),
            ));
        }
        if self.envs == 0 || self.envs > self.volumes {
            return Err(crate::Error::Config(format!(
                "envs must be in 1 … volumes ({}), not {}",
                self.volumes, self.envs
            )));
        }
        Ok(())
    }

    pub fn lr_at(&self, update: usize) -> f64 {
        if update < self.supervised_updates {
            return self.supervised_lr;
        }
        let u = update - self.supervised_updates;
        self.lr_schedule.iter().rev().find(|(from, _)| u >= *from).map_or(self.lr_schedule[0].1, |p| p.1)
    }

    /// ε at interaction step `k` of the self-generated phase.
    pub fn eps_at(&self, k: usize) -> f64 {
        let f = (k as f64 / self.eps_steps.max(1) as f64).min(1.0);
        self.eps_start + f * (self.eps_end - self.eps_start)
    }
}

/// One row of the training log.
#[derive(Debug, Clone, Serialize)]
pub struct LogRow {
    pub update: usize,
    pub steps: usize,
    pub episodes: usize,
    pub loss: f64,
    pub mean_return: f64,
    pub final_mm: f64,
    pub eps: f64,
    pub lr: f64,
    /// How often the greedy action equals the supervised policy's on the sampled batches.
    pub agree: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct State {
    update: usize,
    steps: usize,
    self_steps: usize,
    episodes: usize,
    config: DqnConfig,
}

/// Greedy action of one observation (frames, then the previous-action bytes where the
/// environment appends them).
pub fn greedy(net: &SonoQNet, obs: &[u8], device: Device) -> (usize, Vec<f32>) {
    let (x, side) = observation_input(obs, &net.config, device);
    argmax_q(tch::no_grad(|| net.forward_t(&x, side.as_ref(), false)))
}

/// One observation as the net's inputs: the images (1 × 4 × S × S) and the side input: for a
/// net that reads `k` > 0 previous actions, their one-hot blocks from the trailing bytes
/// (missing bytes count as none; extra ones, for a net that reads fewer, are ignored), and
/// for a `heading` net the newest frame's heading.
fn observation_input(obs: &[u8], net: &NetConfig, device: Device) -> (Tensor, Option<Tensor>) {
    let k = net.prev_inputs();
    let (frames, mut prevs) = split_observation(obs, net.frame_len());
    let prev = (k > 0).then(|| {
        prevs.resize(k, None);
        prev_onehot(&prevs, k, device)
    });
    let (x, heading) = to_inputs(frames, 1, net, device);
    (x, side_input(prev, heading))
}

/// The first `k` of each row's previous actions, row after row (for [`prev_onehot`]).
fn first_k(rows: impl Iterator<Item = Prevs>, k: usize) -> Vec<Option<usize>> {
    rows.flat_map(|r| r.into_iter().take(k)).collect()
}

/// The actions before the next observation: `a`, then the older ones.
fn shifted(mut p: Prevs, a: usize) -> Prevs {
    p.rotate_right(1);
    p[0] = Some(a);
    p
}

fn argmax_q(q: Tensor) -> (usize, Vec<f32>) {
    let q = Vec::<f32>::try_from(q.to_device(Device::Cpu).view([-1])).expect("10 Q-values");
    let a = (0..q.len()).max_by(|&i, &j| q[i].total_cmp(&q[j])).expect("10 actions");
    (a, q)
}

/// An episode in progress during training: its volume, frames and return so far.
struct Actor {
    /// Index of its volume's environment.
    e: usize,
    /// Replay ids of the frames of `obs`, oldest first.
    ids: [u64; FRAMES],
    obs: Vec<u8>,
    /// The actions before `obs`, most recent first.
    prevs: Prevs,
    ep_return: f64,
}

impl Actor {
    /// A new episode on a random volume that no other actor uses.
    fn start(envs: &mut [NavEnv], busy: &mut [bool], rng: &mut Rng, replay: &mut Replay, frame_len: usize) -> Actor {
        let idle: Vec<usize> = (0..envs.len()).filter(|&i| !busy[i]).collect();
        let e = idle[(rng.next_u64() % idle.len() as u64) as usize];
        busy[e] = true;
        let first = envs[e].reset(rng);
        let id = replay.add_frame(&first[(FRAMES - 1) * frame_len..FRAMES * frame_len]);
        Actor { e, ids: [id; FRAMES], obs: first, prevs: [None; MAX_PREV_ACTIONS], ep_return: 0.0 }
    }

    fn write(&self, w: &mut Writer) {
        w.usize(self.e);
        self.ids.iter().for_each(|&i| w.u64(i));
        self.prevs.iter().for_each(|p| w.u64(p.map_or(u64::MAX, |a| a as u64)));
        w.f64(self.ep_return);
        w.bytes(&self.obs);
    }

    /// `frames_len`: the bytes of an observation's frames (its previous-action bytes follow).
    fn read(r: &mut Reader, envs: usize, frames_len: usize) -> Result<Actor, CkptError> {
        let e = r.usize("actor volume")?;
        if e >= envs {
            return Err(CkptError::Invalid("actor volume"));
        }
        let mut ids = [0; FRAMES];
        for i in &mut ids {
            *i = r.u64("actor frames")?;
        }
        let mut prevs = [None; MAX_PREV_ACTIONS];
        for p in &mut prevs {
            *p = match r.u64("actor previous actions")? {
                u64::MAX => None,
                a if a < 10 => Some(a as usize),
                _ => return Err(CkptError::Invalid("actor previous actions")),
            };
        }
        let ep_return = r.f64("actor return")?;
        let obs = r.bytes("actor observation")?.to_vec();
        if !(frames_len..=frames_len + MAX_PREV_ACTIONS).contains(&obs.len()) {
            return Err(CkptError::Mismatch {
                what: "actor observation",
                got: obs.len() as u64,
                want: frames_len as u64,
            });
        }
        Ok(Actor { e, ids, obs, prevs, ep_return })
    }
}

/// How a training run is driven; none of it changes what the run computes.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Go on from `out/checkpoint/` where there is one (exactly: see [`train`]).
    pub resume: bool,
    pub progress: bool,
    /// Also keep the policy every n updates as `snapshots/<update>/<view>_<asr|noasr>.*`.
    pub snapshot_every: Option<usize>,
    /// Full checkpoint period, in updates (a checkpoint is also written at the end and at
    /// `stop_at`). Each holds the replay memory: hundreds of MB for the cpu preset.
    pub checkpoint_every: usize,
    /// Stop once this many updates are done (checkpointed), to go on later with `resume`.
    pub stop_at: Option<usize>,
    /// Set from outside (e.g. on SIGINT / SIGTERM): the run stops after the update in
    /// progress, checkpointed.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            resume: false,
            progress: false,
            snapshot_every: None,
            checkpoint_every: 2000,
            stop_at: None,
            stop: None,
        }
    }
}

/// Adam (Kingma & Ba; torch's defaults β = (0.9, 0.999), ε = 1e-8, no weight decay) written
/// out, because tch's optimiser does not expose its moments: a checkpoint must hold them for
/// a resumed run to take the same steps.
struct Adam {
    names: Vec<String>,
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
}

impl Adam {
    const B1: f64 = 0.9;
    const B2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    fn new(vs: &nn::VarStore) -> Adam {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let v = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let (names, params) = vars.into_iter().unzip();
        Adam { names, params, m, v, t: 0 }
    }

    fn backward_step(&mut self, loss: &Tensor, lr: f64) {
        for p in &mut self.params {
            p.zero_grad();
        }
        loss.backward();
        self.t += 1;
        let bc1 = 1.0 - Self::B1.powi(self.t as i32);
        let bc2 = 1.0 - Self::B2.powi(self.t as i32);
        tch::no_grad(|| {
            for ((p, m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(Self::B1).g_add_(&(&g * (1.0 - Self::B1)));
                let _ = v.g_mul_scalar_(Self::B2).g_add_(&(&g * &g * (1.0 - Self::B2)));
                let denom = (&*v / bc2).sqrt() + Self::EPS;
                let _ = p.g_sub_(&(&*m / denom * (lr / bc1)));
            }
        });
    }

    fn save(&self, path: &Path) -> Result<(), crate::Error> {
        let named: Vec<(String, &Tensor)> = self
            .names
            .iter()
            .zip(&self.m)
            .map(|(n, t)| (format!("m.{n}"), t))
            .chain(self.names.iter().zip(&self.v).map(|(n, t)| (format!("v.{n}"), t)))
            .collect();
        Tensor::write_safetensors(&named, path).map_err(crate::Error::at(&path))
    }

    fn load(&mut self, path: &Path, t: u64) -> Result<(), crate::Error> {
        let got: std::collections::HashMap<String, Tensor> =
            Tensor::read_safetensors(path).map_err(crate::Error::at(&path))?.into_iter().collect();
        for (i, n) in self.names.iter().enumerate() {
            for (kind, dst) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let src =
                    got.get(&format!("{kind}.{n}")).ok_or_else(|| crate::Error::at(&path)(format!("no {kind}.{n}")))?;
                if src.size() != dst.size() {
                    return Err(crate::Error::at(&path)(format!(
                        "{kind}.{n} has shape {:?}, not {:?}",
                        src.size(),
                        dst.size()
                    )));
                }
                tch::no_grad(|| dst.copy_(src));
            }
        }
        self.t = t;
        Ok(())
    }
}

/// The large-margin term (DQfD): mean over the batch of max_a [Q(s,a) + m·1(a ≠ a_E)] − Q(s,a_E).
fn large_margin(q_all: &Tensor, experts: &Tensor, margin: f64) -> Tensor {
    let n = q_all.size()[0];
    let experts = experts.unsqueeze(1);
    let margins = Tensor::full([n, 10], margin, (tch::Kind::Float, q_all.device())).scatter_value(1, &experts, 0.0);
    let q_e = q_all.gather(1, &experts, false).squeeze_dim(1);
    ((q_all + margins).max_dim(1, false).0 - q_e).mean(tch::Kind::Float)
}

/// What the log rows average over since the last row.
#[derive(Default)]
struct LogAcc {
    loss_sum: f64,
    loss_n: usize,
    agree_sum: f64,
    /// Return and final distance (mm) of the last 50 episodes.
    returns: std::collections::VecDeque<(f64, f64)>,
}

impl LogAcc {
    fn mean(&self, f: fn(&(f64, f64)) -> f64) -> f64 {
        if self.returns.is_empty() {
            f64::NAN
        } else {
            self.returns.iter().map(f).sum::<f64>() / self.returns.len() as f64
        }
    }
}

const CSV_HEADER: &str = "update,steps,episodes,loss,mean_return,final_mm,eps,lr,agree\n";

/// A training run in progress: everything a checkpoint holds.
struct Run<'a> {
    cfg: &'a DqnConfig,
    view: StdView,
    out: &'a Path,
    device: Device,
    vs: nn::VarStore,
    net: SonoQNet,
    target_vs: nn::VarStore,
    target: SonoQNet,
    adam: Adam,
    envs: Vec<NavEnv>,
    replay: Replay,
    aggregate: Option<Aggregate>,
    rng: Rng,
    st: State,
    busy: Vec<bool>,
    actors: Vec<Actor>,
    stepper: Option<crate::env::BatchStepper>,
    /// Interaction steps since the last update, and updates due before the next round.
    since_update: usize,
    due: usize,
    /// ε of the last round.
    eps: f64,
    acc: LogAcc,
}

/// Trains a policy for `view` on `phantoms`; writes into `out`: `train.csv`, `curves.png`,
/// `checkpoint/` every `checkpoint_every` updates, and `policy.safetensors` + `policy.yaml`;
/// with `snapshot_every` = Some(n), also the policy after every n-th update as
/// `snapshots/<update>/<view>_<asr|noasr>.*` (the layout `sononav evaluate --policies`
/// reads), for choosing among them on a validation set.
///
/// A checkpoint holds the whole run: both nets, Adam's moments, the replay memory, the
/// aggregated expert states, the episodes in progress, the random stream, the schedule's
/// position and the log's running means. On the same machine and thread count, N updates,
/// a stop and a resume to N + M give the weights and log of one run of N + M, byte for byte.
pub fn train(
    cfg: &DqnConfig,
    view: StdView,
    phantoms: &[Phantom],
    out: &Path,
    opts: &TrainOptions,
) -> Result<Vec<LogRow>, crate::Error> {
    if opts.snapshot_every == Some(0) || opts.checkpoint_every == 0 {
        return Err(crate::Error::Config("snapshot_every and checkpoint_every must be ≥ 1".into()));
    }
    let mut run = Run::new(cfg, view, phantoms, out, opts.resume)?;
    run.go(opts)
}

impl<'a> Run<'a> {
    fn new(
        cfg: &'a DqnConfig,
        view: StdView,
        phantoms: &[Phantom],
        out: &'a Path,
        resume: bool,
    ) -> Result<Run<'a>, crate::Error> {
        cfg.validate()?;
        if phantoms.is_empty() {
            return Err(crate::Error::Config("no training volumes".into()));
        }
        if cfg.envs > phantoms.len() {
            return Err(crate::Error::Config(format!(
                "{} episodes side by side need as many volumes, not {}",
                cfg.envs,
                phantoms.len()
            )));
        }
        std::fs::create_dir_all(out).map_err(crate::Error::at(&out))?;
        let device = Device::cuda_if_available();
        tch::manual_seed(cfg.seed as i64);
        let vs = nn::VarStore::new(device);
        let net = SonoQNet::new(&vs.root(), cfg.net)?;
        let mut target_vs = nn::VarStore::new(device);
        let target = SonoQNet::new(&target_vs.root(), cfg.net)?;
        target_vs.copy(&vs).map_err(crate::Error::from)?;
        let adam = Adam::new(&vs);
        let envs: Vec<NavEnv> = phantoms.iter().map(|p| NavEnv::new(p, view, cfg.env)).collect::<Result<_, _>>()?;
        let frame_len = cfg.env.frame_len();
        let stepper = if cfg.envs > 1 && cfg.env.asr && cfg.env.confidence_downsample == 1 {
            Some(crate::env::BatchStepper::new()?)
        } else {
            None
        };
        let mut run = Run {
            cfg,
            view,
            out,
            device,
            vs,
            net,
            target_vs,
            target,
            adam,
            busy: vec![false; envs.len()],
            envs,
            replay: Replay::new(cfg.replay, frame_len),
            aggregate: (cfg.aggregate > 0).then(|| Aggregate::new(cfg.aggregate, FRAMES * frame_len)),
            rng: Rng::new(cfg.seed ^ 0xd0_0d),
            st: State { update: 0, steps: 0, self_steps: 0, episodes: 0, config: cfg.clone() },
            actors: vec![],
            stepper,
            since_update: 0,
            due: 0,
            eps: 0.0,
            acc: LogAcc::default(),
        };
        let dir = checkpoint_dir(out);
        if resume && let Some(dir) = dir {
            run.load_checkpoint(&dir)?;
            truncate_log(&out.join("train.csv"), run.st.update)?;
        } else {
            if resume && out.join("checkpoint.yaml").exists() {
                return Err(crate::Error::at(&out)(
                    "a checkpoint of an older version (weights only), which cannot resume exactly; use a new --out",
                ));
            }
            std::fs::write(out.join("train.csv"), CSV_HEADER).map_err(crate::Error::at(out.join("train.csv")))?;
            for _ in 0..cfg.envs {
                let a = Actor::start(&mut run.envs, &mut run.busy, &mut run.rng, &mut run.replay, frame_len);
                run.actors.push(a);
            }
        }
        Ok(run)
    }

    fn total(&self) -> usize {
        self.cfg.supervised_updates + self.cfg.updates
    }

    fn go(&mut self, opts: &TrainOptions) -> Result<Vec<LogRow>, crate::Error> {
        let total = self.total();
        let bar =
            if opts.progress { indicatif::ProgressBar::new(total as u64) } else { indicatif::ProgressBar::hidden() };
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} updates {msg} ({eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(self.view.name());
        bar.set_position(self.st.update as u64);
        let mut rows = vec![];
        let stop = opts.stop_at.unwrap_or(usize::MAX).min(total);
        if self.st.update < stop {
            loop {
                while self.due > 0 && self.st.update < stop {
                    self.due -= 1;
                    if let Some(row) = self.update(opts)? {
                        // Without a terminal the bar is hidden: the rows are the progress.
                        if !opts.progress || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
                            eprintln!(
                                "{} update {}/{}: loss {:.4} return {:.2} final {:.1} mm ε {:.2}",
                                self.view.name(),
                                row.update,
                                total,
                                row.loss,
                                row.mean_return,
                                row.final_mm,
                                row.eps
                            );
                        }
                        rows.push(row);
                    }
                    bar.set_position(self.st.update as u64);
                    bar.set_message(format!(
                        "loss {:.4} return {:.2} ε {:.2}",
                        self.acc.loss_sum / self.acc.loss_n.max(1) as f64,
                        self.acc.mean(|r| r.0),
                        self.eps
                    ));
                    if self.st.update.is_multiple_of(opts.checkpoint_every) && self.st.update < stop {
                        self.save_checkpoint()?;
                    }
                    if stopped(opts) {
                        break;
                    }
                }
                if self.st.update >= stop || stopped(opts) {
                    break;
                }
                self.act()?;
            }
            self.save_checkpoint()?;
        }
        bar.finish_and_clear();
        if self.st.update >= total {
            save_policy(&self.vs, self.cfg.net, self.view, &self.out.join("policy"))?;
        }
        Ok(rows)
    }

    /// One round: every episode takes a step; the updates this makes due go to `due`.
    fn act(&mut self) -> Result<(), crate::Error> {
        let cfg = self.cfg;
        let frame_len = cfg.env.frame_len();
        let supervised = self.st.update < cfg.supervised_updates;
        self.eps = if supervised { 0.0 } else { cfg.eps_at(self.st.self_steps) };
        let mut choices = Vec::with_capacity(self.actors.len());
        for ac in &self.actors {
            let expert = self.envs[ac.e].supervised_action_turning(cfg.turn_above_deg).index();
            if let Some(agg) = &mut self.aggregate {
                agg.offer(&ac.obs[..FRAMES * frame_len], ac.prevs, expert, &mut self.rng);
            }
            // The random draw only where DAgger is on: runs without it keep their stream.
            let a = if supervised {
                if cfg.dagger > 0.0 && self.st.update >= cfg.dagger_from && self.rng.uniform() < cfg.dagger {
                    greedy(&self.net, &ac.obs, self.device).0
                } else {
                    expert
                }
            } else if self.rng.uniform() < self.eps {
                (self.rng.next_u64() % 10) as usize
            } else {
                greedy(&self.net, &ac.obs, self.device).0
            };
            choices.push((expert, Action::from_index(a).expect("0…9")));
        }
        let results = {
            // The actors' environments, in actor order (each volume has at most one actor).
            let mut slots: Vec<Option<&mut NavEnv>> = self.envs.iter_mut().map(Some).collect();
            let mut mine: Vec<&mut NavEnv> =
                self.actors.iter().map(|ac| slots[ac.e].take().expect("one actor per volume")).collect();
            let acts: Vec<Action> = choices.iter().map(|c| c.1).collect();
            match &mut self.stepper {
                Some(b) => b.step(&mut mine, &acts),
                None => mine.iter_mut().zip(acts).map(|(e, a)| e.step(a)).collect(),
            }
        };
        for (i, ((next, info), (expert, act))) in results.into_iter().zip(choices).enumerate() {
            let a = act.index();
            let ac = &mut self.actors[i];
            let nid = self.replay.add_frame(&next[(FRAMES - 1) * frame_len..FRAMES * frame_len]);
            // Bootstrapping stops only where the episode really ends (not at the step limit).
            let terminal = matches!(info.end, Some(crate::env::End::Goal | crate::env::End::OutOfPatient));
            self.replay.push(ac.ids, ac.prevs, a, expert, info.reward, nid, terminal);
            ac.prevs = shifted(ac.prevs, a);
            ac.ep_return += info.reward;
            self.st.steps += 1;
            if !supervised {
                self.st.self_steps += 1;
            }
            ac.ids = [ac.ids[1], ac.ids[2], ac.ids[3], nid];
            ac.obs = next;
            if info.end.is_some() {
                self.acc.returns.push_back((ac.ep_return, info.d * 1000.0));
                if self.acc.returns.len() > 50 {
                    self.acc.returns.pop_front();
                }
                self.st.episodes += 1;
                self.busy[ac.e] = false;
                *ac = Actor::start(&mut self.envs, &mut self.busy, &mut self.rng, &mut self.replay, frame_len);
            }
        }
        // One update every `update_every` steps, once the memory holds enough.
        for _ in 0..self.actors.len() {
            self.since_update += 1;
            if self.since_update >= cfg.update_every && self.replay.len() >= cfg.batch.max(cfg.replay / 50) {
                self.since_update = 0;
                self.due += 1;
            }
        }
        Ok(())
    }

    /// One gradient update (TD loss, the large-margin term on the batch, the aggregated
    /// expert states' term), the target refresh, snapshots and, when due, a log row.
    fn update(&mut self, opts: &TrainOptions) -> Result<Option<LogRow>, crate::Error> {
        let cfg = self.cfg;
        let (device, n) = (self.device, cfg.batch);
        let lr = cfg.lr_at(self.st.update);
        let b = self.replay.sample(n, &mut self.rng);
        let (x, h) = to_inputs(&b.obs, n, &cfg.net, device);
        let (x2, h2) = to_inputs(&b.next, n, &cfg.net, device);
        let acts = Tensor::from_slice(&b.actions).to_device(device).unsqueeze(1);
        let r = Tensor::from_slice(&b.rewards).to_device(device);
        let d = Tensor::from_slice(&b.done).to_device(device);
        let k = cfg.net.prev_actions;
        let (p, p2) = if cfg.net.prev_action {
            let next_prevs = first_k(b.prevs.iter().zip(&b.actions).map(|(&p, &a)| shifted(p, a as usize)), k);
            let hidden = [None; MAX_PREV_ACTIONS];
            let rng = &mut self.rng;
            let seen = first_k(
                b.prevs
                    .iter()
                    .map(|&p| if cfg.prev_dropout > 0.0 && rng.uniform() < cfg.prev_dropout { hidden } else { p }),
                k,
            );
            (Some(prev_onehot(&seen, k, device)), Some(prev_onehot(&next_prevs, k, device)))
        } else {
            (None, None)
        };
        let (p, p2) = (side_input(p, h), side_input(p2, h2));
        let q_next = tch::no_grad(|| self.target.forward_t(&x2, p2.as_ref(), false).max_dim(1, false).0);
        let y = r + (1.0 - d) * cfg.gamma * q_next;
        let q_all = self.net.forward_t(&x, p.as_ref(), true);
        let experts_t = Tensor::from_slice(&b.experts).to_device(device);
        let agree = f64::try_from(
            q_all.argmax(1, false).eq_tensor(&experts_t).to_kind(tch::Kind::Float).mean(tch::Kind::Float),
        )
        .map_err(crate::Error::from)?;
        let q = q_all.gather(1, &acts, false).squeeze_dim(1);
        let mut loss = q.smooth_l1_loss(&y, tch::Reduction::Mean, 1.0);
        if cfg.margin_weight > 0.0 {
            loss += cfg.margin_weight * large_margin(&q_all, &experts_t, cfg.margin);
        }
        if let Some(agg) = &self.aggregate
            && cfg.aggregate_weight > 0.0
            && agg.len() >= n
        {
            let (states, prevs, experts) = agg.sample(n, &mut self.rng);
            let (xa, ha) = to_inputs(&states, n, &cfg.net, device);
            let pa = cfg.net.prev_action.then(|| prev_onehot(&first_k(prevs.into_iter(), k), k, device));
            let pa = side_input(pa, ha);
            let qa = self.net.forward_t(&xa, pa.as_ref(), true);
            let ea = Tensor::from_slice(&experts).to_device(device);
            loss += cfg.aggregate_weight * large_margin(&qa, &ea, cfg.margin);
        }
        self.adam.backward_step(&loss, lr);
        let l = f64::try_from(&loss).map_err(crate::Error::from)?;
        if !l.is_finite() {
            return Err(crate::Error::Config(format!("the loss diverged at update {}", self.st.update)));
        }
        self.acc.loss_sum += l;
        self.acc.loss_n += 1;
        self.acc.agree_sum += agree;
        self.st.update += 1;
        let u = self.st.update;
        if u.is_multiple_of(cfg.target_every) {
            self.target_vs.copy(&self.vs).map_err(crate::Error::from)?;
        }
        if opts.snapshot_every.is_some_and(|k| u.is_multiple_of(k)) {
            let dir = self.out.join("snapshots").join(u.to_string());
            std::fs::create_dir_all(&dir).map_err(crate::Error::at(&dir))?;
            save_policy(&self.vs, cfg.net, self.view, &dir.join(policy_name(self.view, cfg.env.asr)))?;
        }
        if !(u.is_multiple_of(cfg.log_every) || u == self.total()) {
            return Ok(None);
        }
        let acc = std::mem::take(&mut self.acc.loss_n);
        let row = LogRow {
            update: u,
            steps: self.st.steps,
            episodes: self.st.episodes,
            loss: self.acc.loss_sum / acc as f64,
            mean_return: self.acc.mean(|r| r.0),
            final_mm: self.acc.mean(|r| r.1),
            eps: self.eps,
            lr,
            agree: self.acc.agree_sum / acc as f64,
        };
        (self.acc.loss_sum, self.acc.agree_sum) = (0.0, 0.0);
        let csv = self.out.join("train.csv");
        let mut f = std::fs::OpenOptions::new().append(true).create(true).open(&csv).map_err(crate::Error::at(&csv))?;
        writeln!(
            f,
            "{},{},{},{:.6},{:.4},{:.3},{:.4},{:e},{:.3}",
            row.update, row.steps, row.episodes, row.loss, row.mean_return, row.final_mm, row.eps, row.lr, row.agree
        )
        .map_err(crate::Error::at(&csv))?;
        crate::plot::curves(&self.out.join("curves.png"), &csv)
            .map_err(crate::Error::at(self.out.join("curves.png")))?;
        Ok(Some(row))
    }

    /// Writes `checkpoint/` beside the old one and then swaps them, so a kill at any moment
    /// leaves one whole checkpoint.
    fn save_checkpoint(&self) -> Result<(), crate::Error> {
        let tmp = self.out.join("checkpoint.tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(crate::Error::at(&tmp))?;
        let err = |e: &dyn std::fmt::Display| crate::Error::File { path: tmp.clone(), reason: e.to_string() };
        self.vs.save(tmp.join("online.safetensors")).map_err(|e| err(&e))?;
        self.target_vs.save(tmp.join("target.safetensors")).map_err(|e| err(&e))?;
        self.adam.save(&tmp.join("adam.safetensors"))?;
        let mut w = Writer::new();
        w.u64(self.rng.state());
        w.u64(self.adam.t);
        w.usize(self.since_update);
        w.usize(self.due);
        w.f64(self.eps);
        w.f64(self.acc.loss_sum);
        w.usize(self.acc.loss_n);
        w.f64(self.acc.agree_sum);
        w.usize(self.acc.returns.len());
        self.acc.returns.iter().for_each(|&(a, b)| {
            w.f64(a);
            w.f64(b)
        });
        w.usize(self.busy.len());
        self.busy.iter().for_each(|&b| w.bool(b));
        w.usize(self.actors.len());
        self.actors.iter().for_each(|a| a.write(&mut w));
        self.envs.iter().for_each(|e| e.write_state(&mut w));
        self.replay.write(&mut w);
        if let Some(agg) = &self.aggregate {
            agg.write(&mut w);
        }
        std::fs::write(tmp.join("state.bin"), &w.buf).map_err(|e| err(&e))?;
        std::fs::write(tmp.join("state.yaml"), serde_yaml::to_string(&self.st).map_err(crate::Error::from)?)
            .map_err(|e| err(&e))?;
        let dir = self.out.join("checkpoint");
        let old = self.out.join("checkpoint.old");
        let _ = std::fs::remove_dir_all(&old);
        if dir.exists() {
            std::fs::rename(&dir, &old).map_err(crate::Error::at(&dir))?;
        }
        std::fs::rename(&tmp, &dir).map_err(crate::Error::at(&dir))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    fn load_checkpoint(&mut self, dir: &Path) -> Result<(), crate::Error> {
        let at = |e: &dyn std::fmt::Display| crate::Error::File { path: dir.to_path_buf(), reason: e.to_string() };
        let text = std::fs::read_to_string(dir.join("state.yaml")).map_err(|e| at(&e))?;
        let st: State = serde_yaml::from_str(&text).map_err(|e| at(&e))?;
        if st.config != *self.cfg {
            return Err(crate::Error::Config(format!(
                "{}: made with other settings; use a new --out or drop --resume",
                dir.display()
            )));
        }
        self.vs.load(dir.join("online.safetensors")).map_err(|e| at(&e))?;
        self.target_vs.load(dir.join("target.safetensors")).map_err(|e| at(&e))?;
        let bytes = std::fs::read(dir.join("state.bin")).map_err(|e| at(&e))?;
        let mut r = Reader::new(&bytes).map_err(|e| at(&e))?;
        let frame_len = self.cfg.env.frame_len();
        let mut body = || -> Result<u64, CkptError> {
            self.rng = Rng::from_state(r.u64("random stream")?);
            let adam_t = r.u64("optimiser step")?;
            self.since_update = r.usize("update counter")?;
            self.due = r.usize("updates due")?;
            self.eps = r.f64("ε")?;
            self.acc.loss_sum = r.f64("log")?;
            self.acc.loss_n = r.usize("log")?;
            self.acc.agree_sum = r.f64("log")?;
            let n = r.count(16, "log returns")?;
            self.acc.returns =
                (0..n).map(|_| Ok((r.f64("log returns")?, r.f64("log returns")?))).collect::<Result<_, _>>()?;
            r.expect(self.envs.len() as u64, "volumes")?;
            for b in &mut self.busy {
                *b = r.bool("busy volumes")?;
            }
            r.expect(self.cfg.envs as u64, "episodes side by side")?;
            let n = self.envs.len();
            self.actors =
                (0..self.cfg.envs).map(|_| Actor::read(&mut r, n, FRAMES * frame_len)).collect::<Result<_, _>>()?;
            for e in &mut self.envs {
                e.read_state(&mut r)?;
            }
            self.replay = Replay::read(&mut r, self.cfg.replay, frame_len)?;
            if self.aggregate.is_some() {
                self.aggregate = Some(Aggregate::read(&mut r, self.cfg.aggregate, FRAMES * frame_len)?);
            }
            Ok(adam_t)
        };
        let adam_t = body().map_err(|e| at(&e))?;
        r.finish().map_err(|e| at(&e))?;
        self.adam.load(&dir.join("adam.safetensors"), adam_t)?;
        self.st = st;
        Ok(())
    }
}

fn stopped(opts: &TrainOptions) -> bool {
    opts.stop.as_ref().is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
}

/// The checkpoint to resume from: `checkpoint/`, or `checkpoint.old/` where a kill came
/// between the two renames of [`Run::save_checkpoint`].
fn checkpoint_dir(out: &Path) -> Option<std::path::PathBuf> {
    ["checkpoint", "checkpoint.old"].into_iter().map(|d| out.join(d)).find(|d| d.join("state.bin").exists())
}

/// Drops the log rows written after the checkpoint a run resumes from.
fn truncate_log(csv: &Path, update: usize) -> Result<(), crate::Error> {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|_| CSV_HEADER.into());
    let mut keep = String::from(CSV_HEADER);
    for line in text.lines().skip(1) {
        if line.split(',').next().and_then(|u| u.parse::<usize>().ok()).is_some_and(|u| u <= update) {
            keep += line;
            keep.push('\n');
        }
    }
    std::fs::write(csv, keep).map_err(crate::Error::at(&csv))
}

/// The file stem of a view's policy: `<view>_<asr|noasr>` (shipped, snapshots, `--policies`).
pub fn policy_name(view: StdView, asr: bool) -> String {
    format!("{}_{}", view.name().to_ascii_lowercase(), if asr { "asr" } else { "noasr" })
}

/// A shipped policy: `<workspace>/models/rl_policy/v2/<view>_<asr|noasr>` (the v2 snapshots,
/// models/rl_policy/v2/README.md), what the node, `sononav evaluate` and the benchmarks load
/// by default.
pub fn shipped(view: StdView, asr: bool) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/rl_policy/v2").join(policy_name(view, asr))
}

/// What a policy file says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    pub net: NetConfig,
    pub view: StdView,
}

pub fn save_policy(vs: &nn::VarStore, net: NetConfig, view: StdView, stem: &Path) -> Result<(), crate::Error> {
    vs.save(stem.with_extension("safetensors")).map_err(crate::Error::from)?;
    let meta = PolicyMeta { net, view };
    let y = stem.with_extension("yaml");
    std::fs::write(&y, serde_yaml::to_string(&meta)?).map_err(crate::Error::at(&y))
}

/// A trained policy: its variables, net, inference net and metadata.
pub struct Policy {
    pub vs: nn::VarStore,
    pub net: SonoQNet,
    /// `net` frozen at load; `act` runs it.
    pub frozen: FrozenQNet,
    pub meta: PolicyMeta,
}

impl Policy {
    pub fn load(stem: &Path, device: Device) -> Result<Policy, crate::Error> {
        let y = stem.with_extension("yaml");
        let text = std::fs::read_to_string(&y).map_err(crate::Error::at(&y))?;
        let meta: PolicyMeta = serde_yaml::from_str(&text).map_err(crate::Error::at(&y))?;
        let mut vs = nn::VarStore::new(device);
        let net = SonoQNet::new(&vs.root(), meta.net).map_err(crate::Error::at(&y))?;
        let w = stem.with_extension("safetensors");
        vs.load(&w).map_err(crate::Error::at(&w))?;
        let frozen = net.freeze();
        Ok(Policy { vs, net, frozen, meta })
    }

    /// Greedy action and the 10 Q-values of one observation: `4 × S × S` frames, then, for a
    /// `prev_action` net, the previous actions' bytes, most recent first (`env::NO_ACTION`
    /// for none; a net ignores those it does not take, and reads missing ones as none).
    pub fn act(&self, obs: &[u8]) -> (usize, Vec<f32>) {
        let (x, side) = observation_input(obs, &self.meta.net, self.vs.device());
        argmax_q(self.frozen.forward(&x, side.as_ref()))
    }

    /// The environment settings this policy's observations need (its input size and, for a
    /// `prev_action` net, the previous-action bytes) on top of `env`.
    pub fn env_config(&self, env: EnvConfig) -> EnvConfig {
        let n = &self.meta.net;
        EnvConfig {
            obs_size: n.input,
            prev_action: n.prev_action,
            prev_actions: n.prev_actions,
            heading: n.heading,
            ..env
        }
    }
}

/// Writes at `out` (a stem: `.safetensors` + `.yaml`) the mean of the weights of the policies
/// at `stems` (stochastic weight averaging along one run). They must share one net and view
/// (the same `.yaml`) and the same variables. Every variable is averaged, batch norm's running
/// statistics included: they are not recomputed for the averaged weights, as SWA proper does
/// (Izmailov et al. 2018). Sums in f64, so the order of the stems changes nothing beyond f32
/// rounding.
pub fn average_policies(stems: &[&Path], out: &Path) -> Result<(), crate::Error> {
    let first = stems.first().ok_or_else(|| crate::Error::Config("no policies to average".into()))?;
    let yaml = |s: &Path| {
        let y = s.with_extension("yaml");
        std::fs::read_to_string(&y).map_err(crate::Error::at(&y))
    };
    let meta = yaml(first)?;
    serde_yaml::from_str::<PolicyMeta>(&meta).map_err(crate::Error::at(first.with_extension("yaml")))?;
    let mut sum: std::collections::BTreeMap<String, Tensor> = Default::default();
    for (i, s) in stems.iter().enumerate() {
        if yaml(s)? != meta {
            return Err(crate::Error::Config(format!("{}: another net or view than {}", s.display(), first.display())));
        }
        let w = s.with_extension("safetensors");
        let named = Tensor::read_safetensors(&w).map_err(crate::Error::at(&w))?;
        let other =
            |why: String| crate::Error::File { path: w.clone(), reason: format!("{why} than {}", first.display()) };
        if i > 0 && named.len() != sum.len() {
            return Err(other(format!("{} variables, other", named.len())));
        }
        for (name, t) in named {
            let t = t.to_kind(tch::Kind::Double);
            if i == 0 {
                sum.insert(name, t);
                continue;
            }
            // Same count and every name found: the same variables.
            match sum.get_mut(&name) {
                Some(acc) if acc.size() == t.size() => *acc += t,
                Some(acc) => return Err(other(format!("{name} is {:?}, not {:?} as", t.size(), acc.size()))),
                None => return Err(other(format!("{name} is another variable"))),
            }
        }
    }
    let n = stems.len() as f64;
    let avg: Vec<(String, Tensor)> = sum.into_iter().map(|(k, v)| (k, (v / n).to_kind(tch::Kind::Float))).collect();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(crate::Error::at(dir))?;
    }
    let w = out.with_extension("safetensors");
    Tensor::write_safetensors(&avg, &w).map_err(crate::Error::at(&w))?;
    let y = out.with_extension("yaml");
    std::fs::write(&y, meta).map_err(crate::Error::at(&y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_average_of_policies_is_the_mean_of_their_weights_and_refuses_other_nets() {
        let root = std::env::temp_dir().join(format!("dqn_average_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = Dir(root);
        let net = NetConfig { input: 30, width: 2, coord: false, prev_action: false, prev_actions: 1, heading: false };
        let stems: Vec<_> = (0..3).map(|i| dir.path().join(format!("p{i}/psl_asr"))).collect();
        let mut weights = vec![];
        for (i, s) in stems.iter().enumerate() {
            tch::manual_seed(i as i64);
            let vs = nn::VarStore::new(Device::Cpu);
            SonoQNet::new(&vs.root(), net).unwrap();
            // Every variable its own random values (batch norm starts at 0 and 1 in each net).
            tch::no_grad(|| {
                for (_, mut v) in vs.variables() {
                    v.copy_(&Tensor::randn_like(&v));
                }
            });
            std::fs::create_dir_all(s.parent().unwrap()).unwrap();
            save_policy(&vs, net, StdView::Psl, s).unwrap();
            weights.push(vs.variables());
        }
        let refs: Vec<&Path> = stems.iter().map(|s| s.as_path()).collect();
        let out = dir.path().join("avg/psl_asr");
        average_policies(&refs, &out).unwrap();
        let avg = Policy::load(&out, Device::Cpu).unwrap();
        let vars = avg.vs.variables();
        assert_eq!(vars.len(), weights[0].len());
        for (name, t) in &vars {
            let mean = (&weights[0][name] + &weights[1][name] + &weights[2][name]) / 3.0;
            let gap = (t - mean).abs().max().double_value(&[]);
            assert!(gap < 1e-6, "{name}: {gap}");
            assert!((t - &weights[0][name]).abs().max().double_value(&[]) > 1e-4, "{name} is the first policy's");
        }
        // Another net (width), a missing file and no stems at all are errors, not a result.
        let wide = dir.path().join("wide/psl_asr");
        let vs = nn::VarStore::new(Device::Cpu);
        let net4 = NetConfig { width: 4, ..net };
        SonoQNet::new(&vs.root(), net4).unwrap();
        std::fs::create_dir_all(wide.parent().unwrap()).unwrap();
        save_policy(&vs, net4, StdView::Psl, &wide).unwrap();
        let e = average_policies(&[refs[0], wide.as_path()], &out).unwrap_err();
        assert!(e.to_string().contains("another net"), "{e}");
        let gone = dir.path().join("gone/psl_asr");
        assert!(average_policies(&[refs[0], gone.as_path()], &out).is_err());
        assert!(average_policies(&[], &out).is_err());
        // A file whose yaml matches but whose tensors do not: named, not averaged.
        std::fs::create_dir_all(gone.parent().unwrap()).unwrap();
        std::fs::copy(refs[0].with_extension("yaml"), gone.with_extension("yaml")).unwrap();
        std::fs::copy(wide.with_extension("safetensors"), gone.with_extension("safetensors")).unwrap();
        let e = average_policies(&[refs[0], gone.as_path()], &out).unwrap_err();
        assert!(e.to_string().contains("gone"), "{e}");
    }

    /// A scratch folder removed when the test ends, passed or not.
    struct Dir(std::path::PathBuf);
    impl Dir {
        fn path(&self) -> &Path {
            &self.0
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn tiny() -> DqnConfig {
        DqnConfig {
            net: NetConfig { input: 30, width: 2, coord: false, prev_action: false, prev_actions: 1, heading: false },
            env: EnvConfig {
                asr: true,
                obs_size: 30,
                confidence_downsample: 2,
                step: scan_model::StepConfig { max_steps: 20, ..Default::default() },
                ..Default::default()
            },
            replay: 64,
            batch: 4,
            update_every: 2,
            target_every: 3,
            gamma: 0.9,
            supervised_updates: 4,
            supervised_lr: 1e-3,
            updates: 4,
            eps_start: 0.5,
            eps_end: 0.1,
            eps_steps: 10,
            lr_schedule: vec![(0, 1e-3), (2, 5e-4)],
            margin_weight: 1.0,
            margin: 0.8,
            prev_dropout: 0.0,
            turn_above_deg: 0.0,
            aggregate: 0,
            aggregate_weight: 0.0,
            dagger: 0.0,
            dagger_from: 0,
            volumes: 1,
            extra_subjects: 0,
            envs: 1,
            seed: 3,
            log_every: 4,
        }
    }

    #[test]
    fn schedules_follow_the_preset() {
        let p = DqnConfig::paper(true);
        assert_eq!(p.lr_at(0), 0.01);
        assert_eq!(p.lr_at(10_000 + 39_999), 0.01);
        assert_eq!(p.lr_at(10_000 + 40_000), 1e-3);
        assert_eq!(p.lr_at(10_000 + 80_000), 5e-4);
        assert_eq!(p.lr_at(10_000 + 110_000), 1e-4);
        assert_eq!(p.lr_at(10_000 + 199_999), 1e-4);
        assert!((p.eps_at(0) - 0.5).abs() < 1e-12 && (p.eps_at(50_000) - 0.3).abs() < 1e-12);
        assert!((p.eps_at(100_000) - 0.1).abs() < 1e-12 && (p.eps_at(500_000) - 0.1).abs() < 1e-12);
        p.validate().unwrap();
        DqnConfig::cpu(false).validate().unwrap();
        DqnConfig::cpu_v1(true).validate().unwrap();
        assert_eq!((DqnConfig::cpu(true).volumes, DqnConfig::cpu_v1(true).volumes), (25, 10));
        // The paper's labels in `paper` and `cpu-v1`; one way round above 45° in `cpu`.
        assert_eq!(
            [DqnConfig::paper(true), DqnConfig::cpu_v1(true), DqnConfig::cpu(true)].map(|c| c.turn_above_deg),
            [0.0, 0.0, 45.0]
        );
        let mut bad = tiny();
        bad.net.input = 75;
        assert!(bad.validate().unwrap_err().to_string().contains("observation size"));
        for t in [-1.0, 180.0, f64::NAN] {
            assert!(
                DqnConfig { turn_above_deg: t, ..tiny() }.validate().unwrap_err().to_string().contains("turn_above"),
                "{t}"
            );
        }
        DqnConfig { turn_above_deg: 45.0, ..tiny() }.validate().unwrap();
    }

    /// The small phantom and an empty per-process scratch directory for a training test.
    fn small_phantom_and_dir(name: &str) -> (Phantom, std::path::PathBuf) {
        let spec = sim_probe::PhantomSpec { size: sim_probe::PhantomSize::Small, ..Default::default() };
        let dir = std::env::temp_dir().join(format!("{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        (Phantom::generate(&spec).unwrap(), dir)
    }

    #[test]
    fn a_tiny_run_writes_its_files_resumes_and_its_policy_loads() {
        let (ph, dir) = small_phantom_and_dir("dqn_tiny");
        let cfg = tiny();
        let rows = train(
            &cfg,
            StdView::Psl,
            std::slice::from_ref(&ph),
            &dir,
            &TrainOptions { snapshot_every: Some(4), ..Default::default() },
        )
        .unwrap();
        assert_eq!(rows.last().unwrap().update, 8);
        assert!(rows.iter().all(|r| r.loss.is_finite()));
        for f in [
            "train.csv",
            "curves.png",
            "checkpoint/state.bin",
            "checkpoint/state.yaml",
            "checkpoint/online.safetensors",
            "checkpoint/target.safetensors",
            "checkpoint/adam.safetensors",
            "policy.safetensors",
            "policy.yaml",
        ] {
            assert!(dir.join(f).exists(), "{f}");
        }
        // Snapshots after updates 4 and 8; the last is the final policy, byte for byte.
        for u in [4, 8] {
            let stem = dir.join(format!("snapshots/{u}/psl_asr"));
            assert_eq!(Policy::load(&stem, Device::Cpu).unwrap().meta.view, StdView::Psl, "{u}");
        }
        let bytes = |p: &Path| std::fs::read(p).unwrap();
        assert_eq!(bytes(&dir.join("snapshots/8/psl_asr.safetensors")), bytes(&dir.join("policy.safetensors")));
        assert!(!dir.join("snapshots/2").exists());
        assert!(
            train(
                &cfg,
                StdView::Psl,
                std::slice::from_ref(&ph),
                &dir,
                &TrainOptions { resume: true, snapshot_every: Some(0), ..Default::default() }
            )
            .is_err()
        );
        // Resuming a finished run does no more updates and keeps the log.
        let again = train(
            &cfg,
            StdView::Psl,
            std::slice::from_ref(&ph),
            &dir,
            &TrainOptions { resume: true, ..Default::default() },
        )
        .unwrap();
        assert!(again.is_empty());
        let mut other = cfg.clone();
        other.gamma = 0.5;
        assert!(
            train(
                &other,
                StdView::Psl,
                std::slice::from_ref(&ph),
                &dir,
                &TrainOptions { resume: true, ..Default::default() }
            )
            .unwrap_err()
            .to_string()
            .contains("other settings")
        );
        let p = Policy::load(&dir.join("policy"), Device::Cpu).unwrap();
        assert_eq!(p.meta.view, StdView::Psl);
        let (a, q) = p.act(&vec![100u8; 4 * 30 * 30]);
        assert!(a < 10 && q.len() == 10 && q.iter().all(|v| v.is_finite()));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn episodes_side_by_side_train_with_batched_exact_maps() {
        let (ph, dir) = small_phantom_and_dir("dqn_envs");
        // Exact maps, so the three episodes' maps are solved in one batch.
        let mut cfg = tiny();
        cfg.env.confidence_downsample = 1;
        cfg.env.step.max_steps = 4; // episodes end and restart on a free volume
        cfg.volumes = 3;
        cfg.envs = 3;
        let phs = vec![ph.clone(), ph.clone(), ph];
        let rows = train(&cfg, StdView::Psl, &phs, &dir, &TrainOptions { ..Default::default() }).unwrap();
        let last = rows.last().unwrap();
        assert_eq!(last.update, 8);
        assert!(rows.iter().all(|r| r.loss.is_finite()));
        assert_eq!(last.steps % 3, 0, "each round steps every episode once");
        assert!(last.episodes > 0);
        let text = std::fs::read_to_string(dir.join("checkpoint/state.yaml")).unwrap();
        assert!(text.contains("envs: 3"), "the count is part of the run's settings");
        // A single episode writes no `envs` (configs of older runs stay equal).
        assert!(!serde_yaml::to_string(&tiny()).unwrap().contains("envs"));
        let back: DqnConfig = serde_yaml::from_str(&serde_yaml::to_string(&tiny()).unwrap()).unwrap();
        assert_eq!(back.envs, 1);
        // More episodes than volumes: refused, by the config and by the training.
        assert!(DqnConfig { envs: 4, ..cfg.clone() }.validate().unwrap_err().to_string().contains("envs"));
        assert!(DqnConfig { envs: 0, ..cfg.clone() }.validate().is_err());
        let err =
            train(&cfg, StdView::Psl, &phs[..2], &dir.join("two"), &TrainOptions { ..Default::default() }).unwrap_err();
        assert!(err.to_string().contains("volumes"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_previous_action_net_trains_saves_and_reads_the_action_byte() {
        let (ph, dir) = small_phantom_and_dir("dqn_prev");
        let mut cfg = tiny();
        cfg.net.prev_action = true;
        assert!(cfg.validate().unwrap_err().to_string().contains("prev_action"), "net and env must agree");
        cfg.env.prev_action = true;
        cfg.prev_dropout = 0.5;
        let rows =
            train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &TrainOptions { ..Default::default() }).unwrap();
        assert!(rows.iter().all(|r| r.loss.is_finite()));
        let p = Policy::load(&dir.join("policy"), Device::Cpu).unwrap();
        assert!(p.meta.net.prev_action && p.env_config(EnvConfig::default()).prev_action);
        let frames = vec![100u8; 4 * 30 * 30];
        let with = |b: u8| [frames.as_slice(), &[b]].concat();
        // No byte and the NO_ACTION byte are the same input; each action gives its own Q-values.
        assert_eq!(p.act(&frames).1, p.act(&with(crate::env::NO_ACTION)).1);
        let qs: Vec<Vec<f32>> = (0..10).map(|a| p.act(&with(a)).1).collect();
        assert!(qs.iter().all(|q| q.len() == 10 && q.iter().all(|v| v.is_finite())));
        assert!(qs.iter().any(|q| q != &qs[0]), "the previous action changes the Q-values");
        // A policy without the input ignores the byte.
        let plain = DqnConfig { net: NetConfig { prev_action: false, ..cfg.net }, ..tiny() };
        assert!(
            DqnConfig { prev_dropout: 0.5, ..plain.clone() }
                .validate()
                .unwrap_err()
                .to_string()
                .contains("prev_dropout")
        );
        let dir2 = dir.join("plain");
        train(&plain, StdView::Psl, std::slice::from_ref(&ph), &dir2, &TrainOptions { ..Default::default() }).unwrap();
        let p2 = Policy::load(&dir2.join("policy"), Device::Cpu).unwrap();
        assert_eq!(p2.act(&frames).1, p2.act(&with(4)).1);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_three_action_net_trains_and_reads_the_last_three_actions() {
        let (ph, dir) = small_phantom_and_dir("dqn_prev3");
        let mut cfg = tiny();
        cfg.net.prev_action = true;
        cfg.env.prev_action = true;
        cfg.net.prev_actions = 3;
        assert!(cfg.validate().unwrap_err().to_string().contains("prev_action"), "net and env must agree on the count");
        cfg.env.prev_actions = 3;
        train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &TrainOptions { ..Default::default() }).unwrap();
        let p = Policy::load(&dir.join("policy"), Device::Cpu).unwrap();
        assert_eq!(p.meta.net.prev_actions, 3);
        assert_eq!(p.env_config(EnvConfig::default()).prev_actions, 3);
        let frames = vec![100u8; 4 * 30 * 30];
        let with = |b: &[u8]| [frames.as_slice(), b].concat();
        const NO: u8 = crate::env::NO_ACTION;
        // Missing bytes are actions before the start; the oldest of the three counts.
        assert_eq!(p.act(&with(&[4])).1, p.act(&with(&[4, NO, NO])).1);
        assert_ne!(p.act(&with(&[4, 1, 2])).1, p.act(&with(&[4, 1, 7])).1);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn dagger_lets_the_net_drive_in_the_supervised_phase_and_keeps_the_supervised_labels() {
        let (ph, dir) = small_phantom_and_dir("dqn_dagger");
        let mut cfg = tiny();
        // 80 rounds make 40 updates due; none runs (act() alone), so it stays supervised.
        cfg.supervised_updates = 1000;
        cfg.replay = 100;
        let taken = |cfg: &DqnConfig, name: &str| {
            let d = dir.join(name);
            let mut run = Run::new(cfg, StdView::Psl, std::slice::from_ref(&ph), &d, false).unwrap();
            for _ in 0..80 {
                run.act().unwrap();
            }
            assert_eq!(run.st.update, 0);
            let pairs = run.replay.actions_and_experts();
            assert_eq!(pairs.len(), 80);
            pairs.iter().filter(|(a, e)| a != e).count()
        };
        assert_eq!(taken(&cfg, "off"), 0, "without DAgger the supervised policy takes every step");
        cfg.dagger = 1.0;
        cfg.dagger_from = 999;
        assert_eq!(taken(&cfg, "later"), 0, "before dagger_from the supervised policy acts");
        cfg.dagger_from = 0;
        // An untrained net follows the supervised policy's 10-way choice only by chance.
        let all = taken(&cfg, "all");
        assert!(all >= 30, "the net drives: {all} of 80 steps off the supervised label");
        cfg.dagger = 0.5;
        let half = taken(&cfg, "half");
        assert!(half > 0 && half < all, "half the steps: {half} against {all}");
        cfg.dagger = 1.5;
        assert!(cfg.validate().is_err());
        cfg.dagger = 0.5;
        cfg.dagger_from = cfg.supervised_updates;
        assert!(cfg.validate().unwrap_err().to_string().contains("dagger_from"));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Every file of a finished run that must not depend on whether it stopped on the way.
    fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v = vec![];
        for f in ["policy.safetensors", "train.csv", "checkpoint/target.safetensors", "checkpoint/adam.safetensors"] {
            v.push((f.to_string(), std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))));
        }
        v.push(("state.bin".into(), std::fs::read(dir.join("checkpoint/state.bin")).unwrap()));
        v
    }

    #[test]
    fn n_updates_stop_resume_m_is_one_run_of_n_plus_m_byte_for_byte() {
        let (ph, dir) = small_phantom_and_dir("dqn_resume");
        // Two episodes side by side, short ones (restarts on the way), the aggregated expert
        // states, previous actions with dropout, heading bytes in the frames and each
        // episode's augmented look: every piece of state a checkpoint holds.
        let mut cfg = tiny();
        cfg.env.step.max_steps = 5;
        cfg.volumes = 2;
        cfg.envs = 2;
        cfg.supervised_updates = 3;
        cfg.updates = 9;
        cfg.log_every = 2;
        cfg.aggregate = 16;
        cfg.aggregate_weight = 0.5;
        cfg.net.prev_action = true;
        cfg.env.prev_action = true;
        cfg.prev_dropout = 0.5;
        cfg.net.heading = true;
        cfg.env.heading = true;
        cfg.env.augment = true;
        cfg.dagger = 0.5;
        cfg.dagger_from = 1;
        let phs = vec![ph.clone(), ph];
        let once = dir.join("once");
        let opts = TrainOptions { checkpoint_every: 4, ..Default::default() };
        let rows = train(&cfg, StdView::Psl, &phs, &once, &opts).unwrap();
        assert_eq!(rows.last().unwrap().update, 12);
        // Stops mid-episode and, at 5, between two updates of one round; 1 is in the
        // supervised phase.
        for stops in [vec![5], vec![1, 7, 8]] {
            let d = dir.join(format!("stops_{stops:?}"));
            let mut all = vec![];
            for (i, &at) in stops.iter().chain([&12]).enumerate() {
                let o = TrainOptions { resume: i > 0, stop_at: Some(at), ..opts.clone() };
                all.extend(train(&cfg, StdView::Psl, &phs, &d, &o).unwrap());
                assert!(d.join("checkpoint/state.bin").exists());
            }
            assert_eq!(
                all.iter().map(|r| r.update).collect::<Vec<_>>(),
                rows.iter().map(|r| r.update).collect::<Vec<_>>()
            );
            assert_eq!(outputs(&d), outputs(&once), "stopped at {stops:?}");
        }
        // A stop from outside (a signal) is a stop like any other.
        let d = dir.join("flag");
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        let rows = train(&cfg, StdView::Psl, &phs, &d, &TrainOptions { stop: Some(flag), ..opts.clone() }).unwrap();
        assert_eq!(rows.len(), 0, "a flag set before the start stops it at once");
        let text = std::fs::read_to_string(d.join("checkpoint/state.yaml")).unwrap();
        assert!(text.contains("update: 0\n"), "{text}");
        assert!(!d.join("policy.safetensors").exists(), "an unfinished run writes no policy");
        train(&cfg, StdView::Psl, &phs, &d, &TrainOptions { resume: true, ..opts.clone() }).unwrap();
        assert_eq!(outputs(&d), outputs(&once), "stopped by the flag");
        // A checkpoint without its optimiser moments is refused, not resumed from cold.
        let d = dir.join("weights_only");
        train(&cfg, StdView::Psl, &phs, &d, &TrainOptions { stop_at: Some(5), ..opts.clone() }).unwrap();
        std::fs::remove_file(d.join("checkpoint/adam.safetensors")).unwrap();
        let err = train(&cfg, StdView::Psl, &phs, &d, &TrainOptions { resume: true, ..opts.clone() })
            .unwrap_err()
            .to_string();
        assert!(err.contains("adam"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_damaged_checkpoint_is_a_clear_error() {
        let (ph, dir) = small_phantom_and_dir("dqn_damaged");
        let mut cfg = tiny();
        cfg.aggregate = 8;
        cfg.aggregate_weight = 1.0;
        let opts = TrainOptions { stop_at: Some(6), ..Default::default() };
        train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &opts).unwrap();
        let state = dir.join("checkpoint/state.bin");
        let good = std::fs::read(&state).unwrap();
        let resume = TrainOptions { resume: true, ..Default::default() };
        for cut in [0, 7, 20, good.len() / 2, good.len() - 1] {
            std::fs::write(&state, &good[..cut]).unwrap();
            let err = train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &resume).unwrap_err().to_string();
            let want = if cut < 8 { "not a sononav training checkpoint" } else { "ends early" };
            assert!(err.contains(want), "cut at {cut}: {err}");
        }
        let mut longer = good.clone();
        longer.extend_from_slice(b"junk");
        std::fs::write(&state, &longer).unwrap();
        assert!(
            train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &resume)
                .unwrap_err()
                .to_string()
                .contains("after the end")
        );
        // Other settings (here the replay size) are refused, not half-loaded.
        std::fs::write(&state, &good).unwrap();
        let other = DqnConfig { replay: 128, ..cfg.clone() };
        assert!(
            train(&other, StdView::Psl, std::slice::from_ref(&ph), &dir, &resume)
                .unwrap_err()
                .to_string()
                .contains("other settings")
        );
        train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, &resume).unwrap();
        assert!(dir.join("policy.safetensors").exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn an_actor_of_the_wrong_size_or_volume_is_refused() {
        let a = Actor { e: 1, ids: [1, 2, 3, 4], obs: vec![7; 10], prevs: [Some(3), None, None], ep_return: 0.5 };
        let mut w = Writer::new();
        a.write(&mut w);
        let read = |envs, len| Actor::read(&mut Reader::new(&w.buf).unwrap(), envs, len);
        let back = read(2, 10).unwrap();
        assert_eq!((back.e, back.ids, back.prevs, back.obs.len()), (1, [1, 2, 3, 4], [Some(3), None, None], 10));
        // 10 bytes where 4 frames of 3 × 3 (36) are needed, or volume 1 of a one-volume run.
        assert!(matches!(read(2, 36), Err(CkptError::Mismatch { .. })));
        assert!(matches!(read(1, 10), Err(CkptError::Invalid(_))));
    }

    #[test]
    fn adam_written_out_follows_the_closed_form() {
        // One parameter, loss = p·g for a fixed g: after t steps of Adam with constant
        // gradient, m̂ = g and v̂ = g², so each step moves p by lr·g/(|g| + ε).
        let vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root().var("p", &[2], nn::Init::Const(1.0));
        let mut adam = Adam::new(&vs);
        let g = Tensor::from_slice(&[0.5f32, -2.0]);
        for _ in 0..3 {
            adam.backward_step(&(&p * &g).sum(tch::Kind::Float), 0.1);
        }
        let got = Vec::<f32>::try_from(&p).unwrap();
        let want = [1.0 - 0.3 * 0.5 / (0.5 + 1e-8), 1.0 + 0.3 * 2.0 / (2.0 + 1e-8)];
        for (g, w) in got.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    }
}

//! DQN training of SonoQNet (DESIGN.md §5, paper III-B.2): experience replay, a target
//! network, a supervised pre-training phase on experience of the supervised policy, ε-greedy
//! self-play, a stepped learning-rate schedule, checkpoints with resume, a progress bar, a CSV
//! log and PNG curves.

use crate::env::{EnvConfig, FRAMES, MAX_PREV_ACTIONS, NavEnv, split_observation};
use crate::replay::Prevs;
use crate::replay::Replay;
use crate::sonoqnet::{FrozenQNet, NetConfig, SonoQNet, prev_onehot, to_input};
use serde::{Deserialize, Serialize};
use sim_probe::noise::Rng;
use sim_probe::{Action, Phantom, StdView};
use std::io::Write;
use std::path::Path;
use tch::nn::OptimizerConfig;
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
    /// Training volumes used (of the benchmark's 25).
    pub volumes: usize,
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
            volumes: 25,
            envs: 1,
            seed: 0,
            log_every: 1000,
        }
    }

    /// Smaller images (75 × 75), a net of half the width, the reduced-accuracy confidence map
    /// and fewer updates: trains on two CPU cores.
    pub fn cpu(asr: bool) -> DqnConfig {
        DqnConfig {
            net: NetConfig { input: 75, width: 8, coord: false, prev_action: false, prev_actions: 1 },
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
            volumes: 10,
            envs: 1,
            seed: 0,
            log_every: 250,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        self.net.validate()?;
        self.env.validate()?;
        if self.net.input != self.env.obs_size {
            return Err(format!("net input {} ≠ observation size {}", self.net.input, self.env.obs_size));
        }
        if self.net.prev_action != self.env.prev_action || self.net.prev_actions != self.env.prev_actions {
            return Err("net.prev_action(s) and env.prev_action(s) must agree".into());
        }
        if self.replay < self.batch || self.batch == 0 || self.update_every == 0 || self.target_every == 0 {
            return Err("replay ≥ batch ≥ 1, update_every ≥ 1, target_every ≥ 1".into());
        }
        if self.margin_weight.is_nan() || self.margin.is_nan() || self.margin_weight < 0.0 || self.margin < 0.0 {
            return Err("margin_weight and margin must be ≥ 0".into());
        }
        if !(0.0..=1.0).contains(&self.prev_dropout) || (self.prev_dropout > 0.0 && !self.net.prev_action) {
            return Err("prev_dropout must be in [0, 1], and only for a prev_action net".into());
        }
        if !(0.0..180.0).contains(&self.turn_above_deg) {
            return Err("turn_above_deg must be in [0, 180)".into());
        }
        if !(0.0..1.0).contains(&self.gamma) || self.lr_schedule.is_empty() || self.volumes == 0 || self.log_every == 0
        {
            return Err("gamma in [0, 1), a non-empty lr schedule, volumes ≥ 1, log_every ≥ 1".into());
        }
        if self.envs == 0 || self.envs > self.volumes {
            return Err(format!("envs must be in 1 … volumes ({}), not {}", self.volumes, self.envs));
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
    let s = net.config.input;
    let (x, prev) = observation_input(obs, s, net.config.prev_inputs(), device);
    argmax_q(tch::no_grad(|| net.forward_t(&x, prev.as_ref(), false)))
}

/// One observation as the net's inputs: the frames (1 × 4 × S × S) and, for a net that reads
/// `k` > 0 previous actions, their one-hot blocks from the trailing bytes (missing bytes count
/// as none; extra ones, for a net that reads fewer, are ignored).
fn observation_input(obs: &[u8], s: usize, k: usize, device: Device) -> (Tensor, Option<Tensor>) {
    let (frames, mut prevs) = split_observation(obs, s);
    let prev = (k > 0).then(|| {
        prevs.resize(k, None);
        prev_onehot(&prevs, k, device)
    });
    (to_input(frames, 1, s, device), prev)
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
}

/// Trains a policy for `view` on `phantoms`; writes into `out`: `train.csv`, `curves.png`,
/// `checkpoint.safetensors` + `checkpoint.yaml` every `log_every` updates, and
/// `policy.safetensors` + `policy.yaml`; with `snapshot_every` = Some(n), also the policy
/// after every n-th update as `snapshots/<update>/<view>_<asr|noasr>.*` (the layout
/// `sononav evaluate --policies` reads), for choosing among them on a validation set. The
/// replay memory is not checkpointed: a resumed run refills it before updating again.
pub fn train(
    cfg: &DqnConfig,
    view: StdView,
    phantoms: &[Phantom],
    out: &Path,
    resume: bool,
    progress: bool,
    snapshot_every: Option<usize>,
) -> Result<Vec<LogRow>, String> {
    if snapshot_every == Some(0) {
        return Err("snapshot_every must be ≥ 1".into());
    }
    cfg.validate()?;
    if phantoms.is_empty() {
        return Err("no training volumes".into());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let device = Device::cuda_if_available();
    tch::manual_seed(cfg.seed as i64);
    let vs = nn::VarStore::new(device);
    let net = SonoQNet::new(&vs.root(), cfg.net)?;
    let mut target_vs = nn::VarStore::new(device);
    let target = SonoQNet::new(&target_vs.root(), cfg.net)?;
    let mut st = State { update: 0, steps: 0, self_steps: 0, episodes: 0, config: cfg.clone() };
    let state_path = out.join("checkpoint.yaml");
    let csv_path = out.join("train.csv");
    let mut vs = vs;
    if resume && state_path.exists() {
        let text = std::fs::read_to_string(&state_path).map_err(|e| e.to_string())?;
        let s: State = serde_yaml::from_str(&text).map_err(|e| format!("{}: {e}", state_path.display()))?;
        if s.config != *cfg {
            return Err(format!(
                "{}: made with other settings; use a new --out or drop --resume",
                state_path.display()
            ));
        }
        vs.load(out.join("checkpoint.safetensors")).map_err(|e| e.to_string())?;
        st = s;
    } else {
        std::fs::write(&csv_path, "update,steps,episodes,loss,mean_return,final_mm,eps,lr,agree\n")
            .map_err(|e| e.to_string())?;
    }
    target_vs.copy(&vs).map_err(|e| e.to_string())?;
    let mut opt = nn::Adam::default().build(&vs, cfg.lr_at(st.update)).map_err(|e| e.to_string())?;
    let mut envs: Vec<NavEnv> = phantoms.iter().map(|p| NavEnv::new(p, view, cfg.env)).collect::<Result<_, _>>()?;
    let s = cfg.env.obs_size;
    let frame_len = s * s;
    let mut replay = Replay::new(cfg.replay, frame_len);
    let mut rng = Rng::new(cfg.seed ^ 0xd0_0d ^ st.update as u64);
    let total = cfg.supervised_updates + cfg.updates;
    let bar = if progress { indicatif::ProgressBar::new(total as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} updates {msg} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(view.name());
    bar.set_position(st.update as u64);
    let mut rows = vec![];
    let (mut loss_sum, mut loss_n, mut agree_sum) = (0.0, 0usize, 0.0);
    let mut returns: std::collections::VecDeque<(f64, f64)> = Default::default();
    if cfg.envs > envs.len() {
        return Err(format!("{} episodes side by side need as many volumes, not {}", cfg.envs, envs.len()));
    }
    let mut stepper = if cfg.envs > 1 && cfg.env.asr && cfg.env.confidence_downsample == 1 {
        Some(crate::env::BatchStepper::new()?)
    } else {
        None
    };
    // The episodes in progress, each on a volume no other one uses.
    let mut busy = vec![false; envs.len()];
    let mut actors: Vec<Actor> = Vec::with_capacity(cfg.envs);
    for _ in 0..cfg.envs {
        actors.push(Actor::start(&mut envs, &mut busy, &mut rng, &mut replay, frame_len));
    }
    let mut since_update = 0usize;
    while st.update < total {
        let supervised = st.update < cfg.supervised_updates;
        let eps = if supervised { 0.0 } else { cfg.eps_at(st.self_steps) };
        let mut choices = Vec::with_capacity(actors.len());
        for ac in &actors {
            let expert = envs[ac.e].supervised_action_turning(cfg.turn_above_deg).index();
            let a = if supervised {
                expert
            } else if rng.uniform() < eps {
                (rng.next_u64() % 10) as usize
            } else {
                greedy(&net, &ac.obs, device).0
            };
            choices.push((expert, Action::from_index(a).expect("0…9")));
        }
        let results = {
            // The actors' environments, in actor order (each volume has at most one actor).
            let mut slots: Vec<Option<&mut NavEnv>> = envs.iter_mut().map(Some).collect();
            let mut mine: Vec<&mut NavEnv> =
                actors.iter().map(|ac| slots[ac.e].take().expect("one actor per volume")).collect();
            let acts: Vec<Action> = choices.iter().map(|c| c.1).collect();
            match &mut stepper {
                Some(b) => b.step(&mut mine, &acts),
                None => mine.iter_mut().zip(acts).map(|(e, a)| e.step(a)).collect(),
            }
        };
        for (i, ((next, info), (expert, act))) in results.into_iter().zip(choices).enumerate() {
            let a = act.index();
            let ac = &mut actors[i];
            let nid = replay.add_frame(&next[(FRAMES - 1) * frame_len..FRAMES * frame_len]);
            // Bootstrapping stops only where the episode really ends (not at the step limit).
            let terminal = matches!(info.end, Some(crate::env::End::Goal | crate::env::End::OutOfPatient));
            replay.push(ac.ids, ac.prevs, a, expert, info.reward, nid, terminal);
            ac.prevs = shifted(ac.prevs, a);
            ac.ep_return += info.reward;
            st.steps += 1;
            if !supervised {
                st.self_steps += 1;
            }
            ac.ids = [ac.ids[1], ac.ids[2], ac.ids[3], nid];
            ac.obs = next;
            if info.end.is_some() {
                returns.push_back((ac.ep_return, info.d * 1000.0));
                if returns.len() > 50 {
                    returns.pop_front();
                }
                st.episodes += 1;
                busy[ac.e] = false;
                *ac = Actor::start(&mut envs, &mut busy, &mut rng, &mut replay, frame_len);
            }
        }
        // One update every `update_every` steps, once the memory holds enough.
        let mut due = 0;
        for _ in 0..actors.len() {
            since_update += 1;
            if since_update >= cfg.update_every && replay.len() >= cfg.batch.max(cfg.replay / 50) {
                since_update = 0;
                due += 1;
            }
        }
        for _ in 0..due {
            if st.update >= total {
                break;
            }
            // One update.
            let lr = cfg.lr_at(st.update);
            opt.set_lr(lr);
            let b = replay.sample(cfg.batch, &mut rng);
            let n = cfg.batch;
            let x = to_input(&b.obs, n, s, device);
            let x2 = to_input(&b.next, n, s, device);
            let acts = Tensor::from_slice(&b.actions).to_device(device).unsqueeze(1);
            let r = Tensor::from_slice(&b.rewards).to_device(device);
            let d = Tensor::from_slice(&b.done).to_device(device);
            let (p, p2) = if cfg.net.prev_action {
                let k = cfg.net.prev_actions;
                let next_prevs = first_k(b.prevs.iter().zip(&b.actions).map(|(&p, &a)| shifted(p, a as usize)), k);
                let hidden = [None; MAX_PREV_ACTIONS];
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
            let q_next = tch::no_grad(|| target.forward_t(&x2, p2.as_ref(), false).max_dim(1, false).0);
            let y = r + (1.0 - d) * cfg.gamma * q_next;
            let q_all = net.forward_t(&x, p.as_ref(), true);
            let experts_t = Tensor::from_slice(&b.experts).to_device(device);
            let agree = f64::try_from(
                q_all.argmax(1, false).eq_tensor(&experts_t).to_kind(tch::Kind::Float).mean(tch::Kind::Float),
            )
            .map_err(|e| e.to_string())?;
            agree_sum += agree;
            let q = q_all.gather(1, &acts, false).squeeze_dim(1);
            let mut loss = q.smooth_l1_loss(&y, tch::Reduction::Mean, 1.0);
            if cfg.margin_weight > 0.0 {
                let experts = experts_t.unsqueeze(1);
                let margins = Tensor::full([n as i64, 10], cfg.margin, (tch::Kind::Float, device))
                    .scatter_value(1, &experts, 0.0);
                let q_e = q_all.gather(1, &experts, false).squeeze_dim(1);
                let jm = (&q_all + margins).max_dim(1, false).0 - q_e;
                loss += cfg.margin_weight * jm.mean(tch::Kind::Float);
            }
            opt.backward_step(&loss);
            let l = f64::try_from(&loss).map_err(|e| e.to_string())?;
            if !l.is_finite() {
                return Err(format!("the loss diverged at update {}", st.update));
            }
            loss_sum += l;
            loss_n += 1;
            st.update += 1;
            bar.inc(1);
            if st.update.is_multiple_of(cfg.target_every) {
                target_vs.copy(&vs).map_err(|e| e.to_string())?;
            }
            if snapshot_every.is_some_and(|n| st.update.is_multiple_of(n)) {
                let dir = out.join("snapshots").join(st.update.to_string());
                std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                save_policy(&vs, cfg.net, view, &dir.join(policy_name(view, cfg.env.asr)))?;
            }
            let mean = |f: fn(&(f64, f64)) -> f64| {
                if returns.is_empty() { f64::NAN } else { returns.iter().map(f).sum::<f64>() / returns.len() as f64 }
            };
            bar.set_message(format!("loss {:.4} return {:.2} ε {:.2}", loss_sum / loss_n as f64, mean(|r| r.0), eps));
            if st.update.is_multiple_of(cfg.log_every) || st.update == total {
                let row = LogRow {
                    update: st.update,
                    steps: st.steps,
                    episodes: st.episodes,
                    loss: loss_sum / loss_n as f64,
                    mean_return: mean(|r| r.0),
                    final_mm: mean(|r| r.1),
                    eps,
                    lr,
                    agree: agree_sum / loss_n as f64,
                };
                let mut f =
                    std::fs::OpenOptions::new().append(true).create(true).open(&csv_path).map_err(|e| e.to_string())?;
                writeln!(
                    f,
                    "{},{},{},{:.6},{:.4},{:.3},{:.4},{:e},{:.3}",
                    row.update,
                    row.steps,
                    row.episodes,
                    row.loss,
                    row.mean_return,
                    row.final_mm,
                    row.eps,
                    row.lr,
                    row.agree
                )
                .map_err(|e| e.to_string())?;
                if !progress {
                    eprintln!(
                        "{} update {}/{}: loss {:.4} return {:.2} final {:.1} mm ε {:.2}",
                        view.name(),
                        row.update,
                        total,
                        row.loss,
                        row.mean_return,
                        row.final_mm,
                        row.eps
                    );
                }
                rows.push(row);
                (loss_sum, loss_n, agree_sum) = (0.0, 0, 0.0);
                vs.save(out.join("checkpoint.safetensors")).map_err(|e| e.to_string())?;
                std::fs::write(&state_path, serde_yaml::to_string(&st).map_err(|e| e.to_string())?)
                    .map_err(|e| e.to_string())?;
                crate::plot::curves(&out.join("curves.png"), &csv_path).map_err(|e| e.to_string())?;
            }
        }
    }
    bar.finish_and_clear();
    save_policy(&vs, cfg.net, view, &out.join("policy"))?;
    Ok(rows)
}

/// The file stem of a view's policy: `<view>_<asr|noasr>` (shipped, snapshots, `--policies`).
pub fn policy_name(view: StdView, asr: bool) -> String {
    format!("{}_{}", view.name().to_ascii_lowercase(), if asr { "asr" } else { "noasr" })
}

/// What a policy file says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    pub net: NetConfig,
    pub view: StdView,
}

pub fn save_policy(vs: &nn::VarStore, net: NetConfig, view: StdView, stem: &Path) -> Result<(), String> {
    vs.save(stem.with_extension("safetensors")).map_err(|e| e.to_string())?;
    let meta = PolicyMeta { net, view };
    std::fs::write(stem.with_extension("yaml"), serde_yaml::to_string(&meta).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())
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
    pub fn load(stem: &Path, device: Device) -> Result<Policy, String> {
        let y = stem.with_extension("yaml");
        let text = std::fs::read_to_string(&y).map_err(|e| format!("{}: {e}", y.display()))?;
        let meta: PolicyMeta = serde_yaml::from_str(&text).map_err(|e| format!("{}: {e}", y.display()))?;
        let mut vs = nn::VarStore::new(device);
        let net = SonoQNet::new(&vs.root(), meta.net).map_err(|e| format!("{}: {e}", y.display()))?;
        let w = stem.with_extension("safetensors");
        vs.load(&w).map_err(|e| format!("{}: {e}", w.display()))?;
        let frozen = net.freeze();
        Ok(Policy { vs, net, frozen, meta })
    }

    /// Greedy action and the 10 Q-values of one observation: `4 × S × S` frames, then, for a
    /// `prev_action` net, the previous actions' bytes, most recent first (`env::NO_ACTION`
    /// for none; a net ignores those it does not take, and reads missing ones as none).
    pub fn act(&self, obs: &[u8]) -> (usize, Vec<f32>) {
        let s = self.meta.net.input;
        let device = self.vs.device();
        let (x, prev) = observation_input(obs, s, self.meta.net.prev_inputs(), device);
        argmax_q(self.frozen.forward(&x, prev.as_ref()))
    }

    /// The environment settings this policy's observations need (its input size and, for a
    /// `prev_action` net, the previous-action bytes) on top of `env`.
    pub fn env_config(&self, env: EnvConfig) -> EnvConfig {
        let n = &self.meta.net;
        EnvConfig { obs_size: n.input, prev_action: n.prev_action, prev_actions: n.prev_actions, ..env }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> DqnConfig {
        DqnConfig {
            net: NetConfig { input: 30, width: 2, coord: false, prev_action: false, prev_actions: 1 },
            env: EnvConfig { asr: true, obs_size: 30, confidence_downsample: 2, max_steps: 20, ..Default::default() },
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
            volumes: 1,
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
        let mut bad = tiny();
        bad.net.input = 75;
        assert!(bad.validate().unwrap_err().contains("observation size"));
        for t in [-1.0, 180.0, f64::NAN] {
            assert!(DqnConfig { turn_above_deg: t, ..tiny() }.validate().unwrap_err().contains("turn_above"), "{t}");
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
        let rows = train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, false, false, Some(4)).unwrap();
        assert_eq!(rows.last().unwrap().update, 8);
        assert!(rows.iter().all(|r| r.loss.is_finite()));
        for f in [
            "train.csv",
            "curves.png",
            "checkpoint.safetensors",
            "checkpoint.yaml",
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
        assert!(train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, true, false, Some(0)).is_err());
        // Resuming a finished run does no more updates and keeps the log.
        let again = train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, true, false, None).unwrap();
        assert!(again.is_empty());
        let mut other = cfg.clone();
        other.gamma = 0.5;
        assert!(
            train(&other, StdView::Psl, std::slice::from_ref(&ph), &dir, true, false, None)
                .unwrap_err()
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
        cfg.env.max_steps = 4; // episodes end and restart on a free volume
        cfg.volumes = 3;
        cfg.envs = 3;
        let phs = vec![ph.clone(), ph.clone(), ph];
        let rows = train(&cfg, StdView::Psl, &phs, &dir, false, false, None).unwrap();
        let last = rows.last().unwrap();
        assert_eq!(last.update, 8);
        assert!(rows.iter().all(|r| r.loss.is_finite()));
        assert_eq!(last.steps % 3, 0, "each round steps every episode once");
        assert!(last.episodes > 0);
        let text = std::fs::read_to_string(dir.join("checkpoint.yaml")).unwrap();
        assert!(text.contains("envs: 3"), "the count is part of the run's settings");
        // A single episode writes no `envs` (configs of older runs stay equal).
        assert!(!serde_yaml::to_string(&tiny()).unwrap().contains("envs"));
        let back: DqnConfig = serde_yaml::from_str(&serde_yaml::to_string(&tiny()).unwrap()).unwrap();
        assert_eq!(back.envs, 1);
        // More episodes than volumes: refused, by the config and by the training.
        assert!(DqnConfig { envs: 4, ..cfg.clone() }.validate().unwrap_err().contains("envs"));
        assert!(DqnConfig { envs: 0, ..cfg.clone() }.validate().is_err());
        let err = train(&cfg, StdView::Psl, &phs[..2], &dir.join("two"), false, false, None).unwrap_err();
        assert!(err.contains("volumes"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_previous_action_net_trains_saves_and_reads_the_action_byte() {
        let (ph, dir) = small_phantom_and_dir("dqn_prev");
        let mut cfg = tiny();
        cfg.net.prev_action = true;
        assert!(cfg.validate().unwrap_err().contains("prev_action"), "net and env must agree");
        cfg.env.prev_action = true;
        cfg.prev_dropout = 0.5;
        let rows = train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, false, false, None).unwrap();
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
        assert!(DqnConfig { prev_dropout: 0.5, ..plain.clone() }.validate().unwrap_err().contains("prev_dropout"));
        let dir2 = dir.join("plain");
        train(&plain, StdView::Psl, std::slice::from_ref(&ph), &dir2, false, false, None).unwrap();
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
        assert!(cfg.validate().unwrap_err().contains("prev_action"), "net and env must agree on the count");
        cfg.env.prev_actions = 3;
        train(&cfg, StdView::Psl, std::slice::from_ref(&ph), &dir, false, false, None).unwrap();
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
}

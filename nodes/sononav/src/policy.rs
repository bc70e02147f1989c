//! `sononav train-policy`, `sononav evaluate`, `sononav roi-analysis` and `sononav bench env|policy`.

use anyhow::{Context, bail};
use rl_policy::dqn::{DqnConfig, Policy, policy_name};
use rl_policy::env::{EnvConfig, NavEnv};
use rl_policy::evaluate::{Mover, evaluate_view, markdown, summarize};
use sim_probe::benchmark::{Split, volumes, volumes_of};
use sim_probe::{Phantom, PhantomModel, PhantomSize, StdView};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn size(s: &str) -> anyhow::Result<PhantomSize> {
    match s {
        "full" => Ok(PhantomSize::Full),
        "small" => Ok(PhantomSize::Small),
        _ => bail!("--size {s:?}: full or small"),
    }
}

/// Which virtual patients a command runs on: the phantom model and, for v2, where its
/// volumes are cached.
#[derive(clap::Args, Clone)]
pub struct Source {
    /// The virtual-patient model: v2 (the shipped models') or v1 (the old geometric phantom:
    /// no shipped models, pass --policies and --recognizer).
    #[arg(long, default_value = "v2")]
    pub model: String,
    /// Where v2 volumes are cached (made on first use, about 30 s each; reused by spec).
    #[arg(long, default_value = "data/cache")]
    pub cache: PathBuf,
}

impl Source {
    pub fn model(&self) -> anyhow::Result<PhantomModel> {
        self.model.parse::<PhantomModel>().map_err(anyhow::Error::msg)
    }

    /// `n` volumes of a split after skipping the first `skip`, with a progress bar.
    pub fn phantoms(
        &self,
        split: Split,
        seed: u64,
        size: PhantomSize,
        skip: usize,
        n: usize,
    ) -> anyhow::Result<Vec<Phantom>> {
        let model = self.model()?;
        let specs: Vec<_> = volumes_of(model, split, seed, size).into_iter().skip(skip).take(n).collect();
        let bar = indicatif::ProgressBar::new(specs.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("loading {msg} volumes [{bar:30}] {pos}/{len} ({eta})")?
                .progress_chars("=> "),
        );
        bar.set_message(format!("{} {}", self.model, split.name()));
        // Without a terminal the bar is hidden: a line per volume, so a log shows the wait
        // (a v2 volume not yet cached takes about 30 s to make).
        let lines = !std::io::IsTerminal::is_terminal(&std::io::stderr());
        let n = specs.len();
        let mut out = vec![];
        for (i, s) in specs.into_iter().enumerate() {
            let t = std::time::Instant::now();
            out.push(Phantom::generate_cached(&s, &self.cache).map_err(anyhow::Error::msg)?);
            bar.inc(1);
            if lines {
                eprintln!(
                    "loaded {} {} volume {}/{n} (subject {} session {}) in {:.1} s",
                    self.model,
                    split.name(),
                    i + 1,
                    s.subject,
                    s.session,
                    t.elapsed().as_secs_f64()
                );
            }
        }
        bar.finish_and_clear();
        Ok(out)
    }
}

#[derive(clap::Args)]
pub struct TrainArgs {
    #[arg(long)]
    pub view: String,
    /// cpu (75 × 75, narrow net, all 25 volumes, 52 000 updates with aggregated expert
    /// states: hours here, resumable), cpu-v1 (what the v1 policies were trained with: 10
    /// volumes, 8 000 updates) or paper (the paper's numbers: a GPU job).
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    #[command(flatten)]
    pub source: Source,
    /// Without the acoustic-shadow reward.
    #[arg(long)]
    pub no_asr: bool,
    #[arg(long)]
    pub out: PathBuf,
    /// Override the number of self-generated updates.
    #[arg(long)]
    pub updates: Option<usize>,
    /// Override the number of updates on the supervised policy's experience (cpu: 2000).
    #[arg(long)]
    pub supervised_updates: Option<usize>,
    /// Also train on the first N further subjects (`extra`: subjects 2000–2099, one volume
    /// each, never used for choosing or testing); a departure from the paper's 14 training
    /// subjects, see models/rl_policy/README.md.
    #[arg(long, value_name = "N")]
    pub extra_subjects: Option<usize>,
    /// Override how many of the benchmark's 25 training volumes are used.
    #[arg(long)]
    pub volumes: Option<usize>,
    /// Override the weight of the large-margin term towards the supervised policy (cpu: 2).
    #[arg(long)]
    pub margin_weight: Option<f64>,
    /// Override the network's width (channels of its first block; cpu: 8, paper: 16).
    #[arg(long)]
    pub width: Option<i64>,
    /// Give the network a fifth input channel with the image column (CoordConv; a departure
    /// from the paper's net, see models/rl_policy/README.md).
    #[arg(long)]
    pub coord: bool,
    /// Give the network the previous action as a second input (a departure from the paper's
    /// net, see models/rl_policy/README.md).
    #[arg(long)]
    pub prev_action: bool,
    /// Give the network the last K actions (1 … 3, most recent first; implies --prev-action):
    /// 3 is one action per move between the 4 frames (see models/rl_policy/README.md).
    #[arg(long, value_name = "K")]
    pub prev_actions: Option<usize>,
    /// Give the network the probe's heading from the robot's kinematics (sin, cos of its turn
    /// about world z) as an input beside the images (a departure from the paper's net, see
    /// models/rl_policy/README.md).
    #[arg(long)]
    pub heading: bool,
    /// Show each training episode through a random look (zoom, depth shift, gain, gamma),
    /// for policies that carry to unseen subjects (a departure from the paper, see
    /// models/rl_policy/README.md).
    #[arg(long)]
    pub augment: bool,
    /// Slice from the compact (bricked) volume layout: about 0.12 GB less memory per volume,
    /// for runs with many --extra-subjects; images within one grey level of the default's.
    #[arg(long)]
    pub compact: bool,
    /// With --prev-action: the fraction of each batch whose previous action is hidden from
    /// the net in an update (0 … 1; default 0).
    #[arg(long)]
    pub prev_dropout: Option<f64>,
    /// Above this orientation error (degrees) the training's supervised labels always turn
    /// the probe one way (RZ+), the same for the mirror-image poses of the symmetric phantom
    /// (see models/rl_policy/README.md; default: the supervised policy throughout).
    #[arg(long, value_name = "DEG")]
    pub turn_above: Option<f64>,
    /// Episodes side by side, each on its own volume (1 … --volumes; default 1, the
    /// paper's). With the exact shadow map their maps are solved in one batch: more steps/s.
    #[arg(long, value_name = "N")]
    pub envs: Option<usize>,
    /// The exact confidence map in the shadow reward (the paper's; the cpu preset's default
    /// is the reduced-accuracy ×2 map).
    #[arg(long)]
    pub exact_map: bool,
    /// Go on from OUT/checkpoint/ exactly where the run stopped (weights, target net, Adam's
    /// moments, replay memory, episodes in progress, random stream, schedule).
    #[arg(long)]
    pub resume: bool,
    /// Write a full checkpoint every N updates (and at the end and at --stop-at).
    #[arg(long, value_name = "N", default_value_t = 2000)]
    pub checkpoint_every: usize,
    /// Stop (checkpointed) once N updates are done in all; go on later with --resume.
    #[arg(long, value_name = "N")]
    pub stop_at: Option<usize>,
    /// Keep a reservoir of N expert-labelled visited states (DAgger) and add their
    /// large-margin term with weight --aggregate-weight (default 1 where N > 0).
    #[arg(long, value_name = "N")]
    pub aggregate: Option<usize>,
    #[arg(long, value_name = "W")]
    pub aggregate_weight: Option<f64>,
    /// DAgger's roll-in: in the supervised phase, from update --dagger-from on (default: a
    /// third of the phase), the net's own greedy action takes each step with probability P;
    /// the labels stay the supervised policy's (a departure from the paper, see
    /// models/rl_policy/README.md).
    #[arg(long, value_name = "P")]
    pub dagger: Option<f64>,
    #[arg(long, value_name = "N")]
    pub dagger_from: Option<usize>,
    /// Also keep the policy every N updates, as OUT/snapshots/<update>/ (an `evaluate
    /// --policies` folder), to choose among them with `select-policy`.
    #[arg(long)]
    pub snapshot_every: Option<usize>,
    /// The benchmark's seed (which volumes are generated).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed of the training itself (initial weights, exploration, episode starts, batches);
    /// default: the benchmark's seed.
    #[arg(long)]
    pub train_seed: Option<u64>,
    #[arg(long, default_value = "full")]
    pub size: String,
}

pub fn train(a: TrainArgs) -> anyhow::Result<()> {
    let view: StdView = a.view.parse()?;
    let mut cfg = match a.preset.as_str() {
        "cpu" => DqnConfig::cpu(!a.no_asr),
        "cpu-v1" => DqnConfig::cpu_v1(!a.no_asr),
        "paper" => DqnConfig::paper(!a.no_asr),
        p => bail!("--preset {p:?}: cpu, cpu-v1 or paper"),
    };
    if let Some(u) = a.updates {
        cfg.updates = u;
    }
    if let Some(u) = a.supervised_updates {
        cfg.supervised_updates = u;
    }
    if let Some(v) = a.volumes {
        cfg.volumes = v;
    }
    if let Some(n) = a.extra_subjects {
        cfg.extra_subjects = n;
    }
    if let Some(w) = a.margin_weight {
        cfg.margin_weight = w;
    }
    if let Some(w) = a.width {
        cfg.net.width = w;
    }
    cfg.net.coord |= a.coord;
    cfg.net.prev_action |= a.prev_action || a.prev_actions.is_some();
    cfg.env.prev_action = cfg.net.prev_action;
    if let Some(k) = a.prev_actions {
        cfg.net.prev_actions = k;
        cfg.env.prev_actions = k;
    }
    cfg.net.heading |= a.heading;
    cfg.env.heading = cfg.net.heading;
    cfg.env.augment |= a.augment;
    cfg.env.compact |= a.compact;
    if let Some(p) = a.prev_dropout {
        cfg.prev_dropout = p;
    }
    if let Some(t) = a.turn_above {
        cfg.turn_above_deg = t;
    }
    if let Some(n) = a.envs {
        cfg.envs = n;
    }
    if a.exact_map {
        cfg.env.confidence_downsample = 1;
    }
    if let Some(n) = a.aggregate {
        cfg.aggregate = n;
        cfg.aggregate_weight = if n > 0 { 1.0 } else { 0.0 };
    }
    if let Some(w) = a.aggregate_weight {
        cfg.aggregate_weight = w;
    }
    if let Some(p) = a.dagger {
        cfg.dagger = p;
        cfg.dagger_from = a.dagger_from.unwrap_or(cfg.supervised_updates / 3);
    } else if a.dagger_from.is_some() {
        bail!("--dagger-from needs --dagger");
    }
    cfg.seed = a.train_seed.unwrap_or(a.seed);
    cfg.validate().map_err(anyhow::Error::msg)?;
    let available = volumes(Split::Train, a.seed, size(&a.size)?).len();
    if cfg.volumes > available {
        bail!("--volumes {}: the benchmark has {available} training volumes", cfg.volumes);
    }
    let extra = sim_probe::benchmark::EXTRA_SUBJECTS.len();
    if cfg.extra_subjects > extra {
        bail!("--extra-subjects {}: the benchmark has {extra} further subjects", cfg.extra_subjects);
    }
    let mut phs = a.source.phantoms(Split::Train, a.seed, size(&a.size)?, 0, cfg.volumes)?;
    if cfg.extra_subjects > 0 {
        phs.extend(a.source.phantoms(Split::Extra, a.seed, size(&a.size)?, 0, cfg.extra_subjects)?);
    }
    std::fs::create_dir_all(&a.out)?;
    std::fs::write(a.out.join("train_config.yaml"), serde_yaml::to_string(&cfg)?)?;
    eprintln!(
        "training {} ({}, shadow reward {}) on {} volumes, {} episode(s) side by side: {} supervised + {} self-generated updates",
        view.name(),
        a.preset,
        !a.no_asr,
        phs.len(),
        cfg.envs,
        cfg.supervised_updates,
        cfg.updates
    );
    let t = Instant::now();
    let rows = rl_policy::dqn::train(
        &cfg,
        view,
        &phs,
        &a.out,
        &rl_policy::dqn::TrainOptions {
            resume: a.resume,
            progress: true,
            snapshot_every: a.snapshot_every,
            checkpoint_every: a.checkpoint_every,
            stop_at: a.stop_at,
            stop: Some(stop_on_signal()?),
        },
    )
    .map_err(anyhow::Error::msg)?;
    if let Some(r) = rows.last() {
        let secs = t.elapsed().as_secs_f64();
        // A resumed run's step count includes the earlier runs: no rate for it.
        let rate =
            if a.resume { String::new() } else { format!(", {:.1} per s with the updates", r.steps as f64 / secs) };
        eprintln!(
            "done in {secs:.0} s ({} env steps{rate}): last loss {:.4}, mean return {:.2}, final distance {:.1} mm; policy in {}",
            r.steps,
            r.loss,
            r.mean_return,
            r.final_mm,
            a.out.join("policy.safetensors").display()
        );
    }
    Ok(())
}

/// A flag that SIGINT or SIGTERM sets (a watcher thread with its own runtime): the training
/// stops after the update in progress and writes a checkpoint, so `--resume` goes on exactly.
fn stop_on_signal() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use tokio::signal::unix::{SignalKind, signal};
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (mut int, mut term) =
        rt.block_on(async { anyhow::Ok((signal(SignalKind::interrupt())?, signal(SignalKind::terminate())?)) })?;
    let f = flag.clone();
    std::thread::spawn(move || {
        rt.block_on(async {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        });
        eprintln!("stopping after this update; writing a checkpoint (--resume goes on from it)");
        f.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    Ok(flag)
}

/// Where shipped policies live: `models/rl_policy/v2/<view>_<asr|noasr>` (v2 patients only;
/// the v1 policies were retired with v1 as the default, models/rl_policy/README.md).
pub fn shipped_policy(model: PhantomModel, view: StdView, asr: bool) -> anyhow::Result<PathBuf> {
    match model {
        PhantomModel::V1 => bail!(
            "no policies are shipped for the v1 patients (retired 2026-12-24, models/rl_policy/README.md); \
             pass --policies DIR"
        ),
        PhantomModel::V2 => Ok(rl_policy::dqn::shipped(view, asr)),
    }
}

/// Loads the policy at `stem` and checks that it was trained for `view`.
fn load_policy(stem: &Path, view: StdView) -> anyhow::Result<Policy> {
    let policy = Policy::load(stem, tch::Device::cuda_if_available()).map_err(anyhow::Error::msg)?;
    if policy.meta.view != view {
        bail!("{} is a {} policy, not {}", stem.display(), policy.meta.view.name(), view.name());
    }
    Ok(policy)
}

/// The Table III protocol's draw: starts per volume, benchmark seed, volume size.
#[derive(clap::Args)]
pub struct ProtocolArgs {
    #[arg(long, default_value_t = 3)]
    pub starts: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "full")]
    pub size: String,
    /// Draw each start at least MM and DEG from the view (default: anywhere, the paper's).
    #[arg(long, value_name = "MM,DEG")]
    pub start_away: Option<String>,
}

impl ProtocolArgs {
    pub fn starts(&self) -> anyhow::Result<rl_policy::evaluate::Starts> {
        let min_away = self.start_away.as_deref().map(crate::acquire::parse_away).transpose()?;
        Ok(rl_policy::evaluate::Starts { per_volume: self.starts, min_away })
    }
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// rl, rl+asr, rl+dl, rl+asr+dl (the dual-agent method through the coordinator core),
    /// rl+dl+lc, rl+asr+dl+lc (the same with the levels counted from the sacrum after the
    /// search, beyond the paper: `coordinator::levels`), rl+dl+ml, rl+asr+dl+ml (the probe
    /// put back on its view's line from a lateral sweep's midline: `coordinator::midline`),
    /// rl+asr+dl+lc+ml (both), any of them +fp (the probe placed at the end where the sweeps
    /// say the view is, upright: `coordinator::place`), random or supervised (random and
    /// supervised are always added as references).
    #[arg(long, value_delimiter = ',', default_value = "rl+asr")]
    pub method: Vec<String>,
    #[command(flatten)]
    pub source: Source,
    /// intra (new sessions of training subjects), inter (unseen subjects), val (10 further new
    /// sessions of the cpu preset's training subjects, disjoint from the test sets: for
    /// choosing among trained policies) or train-rest (the 15 training volumes the cpu preset
    /// does not train on, mostly subjects it has not seen), select (8 held-out subjects
    /// snapshots are chosen on) or population (24 unseen subjects, one volume each: where
    /// generalisation is measured; use --starts 4).
    #[arg(long, default_value = "inter")]
    pub setting: String,
    /// Instead of a split: the one patient of this subject (session 0), e.g. the demo's (17).
    #[arg(long, value_name = "SUBJECT")]
    pub patient: Option<u32>,
    /// Folder with <view>_<asr|noasr>.{safetensors,yaml}; default: the shipped policies
    /// (models/rl_policy/; with --model v2, models/rl_policy/v2/, which has the asr ones only).
    #[arg(long)]
    pub policies: Option<PathBuf>,
    /// View recognizer stem for the +dl methods; default: the shipped cpu weights without MSF
    /// (`cpu_nomsf`; with --model v2, `v2_cpu_nomsf`).
    #[arg(long)]
    pub recognizer: Option<PathBuf>,
    #[arg(long, value_delimiter = ',', default_value = "psl,psap,tsp")]
    pub views: Vec<String>,
    #[command(flatten)]
    pub protocol: ProtocolArgs,
    /// Write results.md, results.json, cases.csv (every episode) and steps.csv (every step of
    /// the environment's episodes, with the supervised policy's action beside the mover's) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn evaluate(a: EvalArgs) -> anyhow::Result<()> {
    let (split, skip) = match a.setting.as_str() {
        "train-rest" => (Split::Train, DqnConfig::cpu_v1(true).volumes),
        "intra" | "inter" | "val" | "select" | "population" => (a.setting.parse().map_err(anyhow::Error::msg)?, 0),
        s => bail!("--setting {s:?}: intra, inter, val, train-rest, select or population"),
    };
    let views: Vec<StdView> = a.views.iter().map(|v| v.parse()).collect::<Result<_, _>>()?;
    let mut methods: Vec<String> = a.method.clone();
    for m in ["supervised", "random"] {
        if !methods.iter().any(|x| x == m) {
            methods.push(m.into());
        }
    }
    let phs = match a.patient {
        Some(subject) => {
            let spec = sim_probe::PhantomSpec {
                seed: a.protocol.seed,
                subject,
                size: size(&a.protocol.size)?,
                model: a.source.model()?,
                ..Default::default()
            };
            vec![Phantom::generate_cached(&spec, &a.source.cache).map_err(anyhow::Error::msg)?]
        }
        None => a.source.phantoms(split, a.protocol.seed, size(&a.protocol.size)?, skip, usize::MAX)?,
    };
    let setting = a.patient.map_or(a.setting.clone(), |s| format!("patient {s}"));
    let starts = a.protocol.starts()?;
    let mut rows = vec![];
    let mut all_cases = vec![];
    let mut recognizer: Option<anyhow::Result<view_recognizer::node::Recognizer>> = None;
    for m in &methods {
        let mut cases = vec![];
        for &view in &views {
            let t = Instant::now();
            let mut c = eval_method(&a, m, view, &phs, starts, &mut recognizer)?;
            eprintln!("{m} {}: {} cases in {:.0} s", view.name(), c.len(), t.elapsed().as_secs_f64());
            cases.append(&mut c);
        }
        rows.extend(summarize(m, &cases));
        all_cases.push((m.clone(), cases));
    }
    let mut table = markdown(&rows);
    table += "\nWhere each episode ended (`rl_policy::evaluate::EndClass`: reached ≤ 5 mm / 5°; orientation only ≤ 5 mm; mirror side; wrong level, a whole number of vertebral pitches along the spine; other):\n\n";
    for (m, cases) in &all_cases {
        table += &rl_policy::evaluate::outcome_markdown(m, cases);
        table += "\n";
    }
    table += "The spread over volumes (in the population setting each volume is its own subject):\n\n";
    for (m, cases) in &all_cases {
        table += &rl_policy::evaluate::volume_markdown(m, cases);
        table += "\n";
    }
    let turns: String = all_cases
        .iter()
        .map(|(m, c)| rl_policy::evaluate::turn_markdown(m, c))
        .filter(|t| !t.is_empty())
        .map(|t| t + "\n")
        .collect();
    if !turns.is_empty() {
        table += "Where the policy leaves the supervised path, by the orientation error before each step (the supervised policy turns the short way):\n\n";
        table += &turns;
    }
    println!(
        "## Table III protocol, {setting} setting ({} volumes × {} starts per view{})\n",
        phs.len(),
        a.protocol.starts,
        starts.min_away.map_or(String::new(), |(m, r)| format!(
            ", each at least {:.0} mm and {:.0}° from the view",
            m * 1000.0,
            r.to_degrees()
        ))
    );
    println!("{table}");
    if let Some(dir) = &a.out {
        write_evaluation(dir, &table, &rows, &all_cases, skip)?;
    }
    Ok(())
}

/// One method's cases for one view (the +dl methods load the recognizer once, into `recognizer`).
fn eval_method(
    a: &EvalArgs,
    m: &str,
    view: StdView,
    phs: &[Phantom],
    starts: rl_policy::evaluate::Starts,
    recognizer: &mut Option<anyhow::Result<view_recognizer::node::Recognizer>>,
) -> anyhow::Result<Vec<rl_policy::evaluate::Case>> {
    let cases = match m {
        "random" => evaluate_view(
            phs,
            view,
            EnvConfig { asr: false, ..Default::default() },
            starts,
            a.protocol.seed,
            &mut Mover::Random,
        ),
        "supervised" => evaluate_view(
            phs,
            view,
            EnvConfig { asr: false, ..Default::default() },
            starts,
            a.protocol.seed,
            &mut Mover::Supervised,
        ),
        m if rl_method(m).is_some() => {
            let (m, checked) = rl_method(m).expect("checked");
            let asr = m.contains("asr");
            let stem = match &a.policies {
                Some(d) => d.join(policy_name(view, asr)),
                None => shipped_policy(a.source.model()?, view, asr)?,
            };
            let policy = load_policy(&stem, view)
                .with_context(|| format!("policy for {} ({m}); train one with `sononav train-policy`", view.name()))?;
            let cfg = DqnConfig::cpu(asr);
            let env = policy.env_config(EnvConfig { asr: false, ..cfg.env });
            let mut f = |obs: &[u8]| policy.act(obs).0;
            if m.ends_with("+dl") {
                let rec = recognizer.get_or_insert_with(|| load_recognizer(a.recognizer.as_deref(), a.source.model()?));
                let rec = rec.as_mut().map_err(|e| anyhow::anyhow!("{e:#}"))?;
                let mut r = |img: &[u8]| rec.probabilities(img, 150, 150).map(f64::from);
                let cc = coordinator::Config { use_recognizer: true, seed: a.protocol.seed, ..Default::default() };
                let mut agents = rl_policy::dual::Agents { policy: &mut f, recognizer: &mut r };
                if checked != Suffixes::default() {
                    let checks = rl_policy::dual::Checks {
                        midline: checked.ml.then(coordinator::midline::MidlinePlan::default),
                        levels: checked.lc.then(coordinator::levels::LevelPlan::default),
                        place: checked.fp.then(coordinator::place::PlacePlan::default),
                    };
                    rl_policy::dual::evaluate_view_checked(
                        phs,
                        view,
                        env,
                        cc,
                        &checks,
                        starts,
                        a.protocol.seed,
                        &mut agents,
                    )
                } else {
                    rl_policy::dual::evaluate_view(phs, view, env, cc, starts, a.protocol.seed, &mut agents)
                }
            } else {
                evaluate_view(phs, view, env, starts, a.protocol.seed, &mut Mover::Policy(&mut f))
            }
        }
        other => {
            bail!(
                "--method {other:?}: rl, rl+asr, rl+dl, rl+asr+dl (each +dl one with any of +lc, +ml, +fp), random or supervised"
            )
        }
    };
    cases.map_err(anyhow::Error::msg)
}

/// An RL method's name split into the policy's part (rl, rl+asr, rl+dl, rl+asr+dl) and the
/// checks after the search (`+lc`, `+ml`, `+fp`, in any order, only with `+dl`), or None.
fn rl_method(m: &str) -> Option<(&str, Suffixes)> {
    let (mut base, mut k) = (m, Suffixes::default());
    loop {
        if let Some(b) = base.strip_suffix("+lc").filter(|_| !k.lc) {
            (base, k.lc) = (b, true);
        } else if let Some(b) = base.strip_suffix("+ml").filter(|_| !k.ml) {
            (base, k.ml) = (b, true);
        } else if let Some(b) = base.strip_suffix("+fp").filter(|_| !k.fp) {
            (base, k.fp) = (b, true);
        } else {
            break;
        }
    }
    let ok =
        matches!(base, "rl" | "rl+asr" | "rl+dl" | "rl+asr+dl") && (base.ends_with("+dl") || k == Suffixes::default());
    ok.then_some((base, k))
}

/// The checks an RL method's name asks for after the search: the level count (`+lc`), the
/// midline sweep (`+ml`) and the fine placement (`+fp`), in any order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Suffixes {
    lc: bool,
    ml: bool,
    fp: bool,
}

/// results.md, results.json, cases.csv and steps.csv of an evaluation in `dir`.
fn write_evaluation(
    dir: &Path,
    table: &str,
    rows: &[rl_policy::evaluate::Summary],
    all_cases: &[(String, Vec<rl_policy::evaluate::Case>)],
    skip: usize,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("results.md"), table)?;
    std::fs::write(dir.join("results.json"), results_json(rows)?)?;
    // Every episode, for the distributions behind the means; `volume` is the index in
    // the benchmark's split (10–24 for train-rest). And every step of the environment's
    // episodes (the +dl methods run through the coordinator, which keeps no trace):
    // where a policy leaves the supervised path.
    let mut csv = String::from(
        "method,view,volume,start,position_mm,orientation_deg,ssim,steps,start_position_mm,start_orientation_deg,start_lateral_mm,start_along_mm,lateral_mm,along_mm,yaw_deg,class\n",
    );
    let mut steps =
        String::from("method,view,volume,start,step,position_mm,orientation_deg,step_mm,action,supervised_action\n");
    for (m, cases) in all_cases {
        let mut start = std::collections::HashMap::new();
        for c in cases {
            let k = start.entry((c.view.name(), c.volume)).or_insert(0usize);
            let (view, volume) = (c.view.name(), c.volume + skip);
            csv += &format!(
                "{m},{view},{volume},{k},{:.3},{:.3},{:.4},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{}\n",
                c.d_mm,
                c.theta_deg,
                c.ssim,
                c.steps,
                c.start_d_mm,
                c.start_theta_deg,
                c.start_offset.lateral_mm,
                c.start_offset.along_mm,
                c.offset.lateral_mm,
                c.offset.along_mm,
                c.offset.yaw_deg,
                c.outcome.name()
            );
            for (i, t) in c.trace.iter().enumerate() {
                steps += &format!(
                    "{m},{view},{volume},{k},{i},{:.3},{:.3},{},{:?},{:?}\n",
                    t.d_mm, t.theta_deg, t.step_mm, t.action, t.supervised
                );
            }
            *k += 1;
        }
    }
    std::fs::write(dir.join("cases.csv"), csv)?;
    std::fs::write(dir.join("steps.csv"), steps)?;
    eprintln!("wrote {}/results.{{md,json}}, cases.csv and steps.csv", dir.display());
    Ok(())
}

#[derive(clap::Args)]
pub struct SelectArgs {
    #[arg(long)]
    pub view: String,
    /// Policies trained without the shadow reward (the `rl` method).
    #[arg(long)]
    pub no_asr: bool,
    /// Training runs made with `train-policy --snapshot-every N`; each RUN/snapshots/<update>/
    /// is a candidate.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Only snapshots from this update on.
    #[arg(long, default_value_t = 0)]
    pub from: usize,
    /// The split to choose on: select (held-out subjects: generalisation) or val (new
    /// sessions of the cpu-v1 preset's training subjects).
    #[arg(long, default_value = "select")]
    pub split: String,
    #[command(flatten)]
    pub source: Source,
    #[command(flatten)]
    pub protocol: ProtocolArgs,
    /// Copy the best candidate's <view>_<asr|noasr>.{safetensors,yaml} into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Ranks training snapshots by the Table III protocol on the held-out subjects (`select`) or
/// the validation sessions (`val`), never a test split: mean final position error, with the random policy on the same starts as reference.
pub fn select(a: SelectArgs) -> anyhow::Result<()> {
    let view: StdView = a.view.parse()?;
    let asr = !a.no_asr;
    let name = policy_name(view, asr);
    let mut candidates = vec![];
    for run in &a.runs {
        let dir = run.join("snapshots");
        let entries =
            std::fs::read_dir(&dir).with_context(|| format!("{}: train with --snapshot-every N", dir.display()))?;
        for e in entries {
            let e = e?;
            let Some(update) = e.file_name().to_str().and_then(|s| s.parse::<usize>().ok()) else { continue };
            if update >= a.from && e.path().join(format!("{name}.safetensors")).exists() {
                candidates.push((run.clone(), update, e.path().join(&name)));
            }
        }
    }
    candidates.sort_by(|x, y| (&x.0, x.1).cmp(&(&y.0, y.1)));
    if candidates.is_empty() {
        bail!("no {name} snapshots from update {} in {:?}", a.from, a.runs);
    }
    let split: Split = a.split.parse().map_err(anyhow::Error::msg)?;
    if !matches!(split, Split::Select | Split::Val) {
        bail!("--split {}: select or val (never a test split)", a.split);
    }
    let phs = a.source.phantoms(split, a.protocol.seed, size(&a.protocol.size)?, 0, usize::MAX)?;
    let env = EnvConfig { asr: false, ..DqnConfig::cpu(asr).env };
    let mean =
        |c: &[rl_policy::evaluate::Case]| rl_policy::evaluate::mean_std(&c.iter().map(|c| c.d_mm).collect::<Vec<_>>());
    let random = mean(
        &evaluate_view(&phs, view, env, a.protocol.starts, a.protocol.seed, &mut Mover::Random)
            .map_err(anyhow::Error::msg)?,
    )
    .0;
    let bar = indicatif::ProgressBar::new(candidates.len() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("validating [{bar:30}] {pos}/{len} snapshots ({eta})")?);
    let mut rows = vec![];
    for (run, update, stem) in candidates {
        let policy = load_policy(&stem, view)?;
        let env = policy.env_config(env);
        let mut f = |obs: &[u8]| policy.act(obs).0;
        let cases = evaluate_view(&phs, view, env, a.protocol.starts, a.protocol.seed, &mut Mover::Policy(&mut f))
            .map_err(anyhow::Error::msg)?;
        let (m, sd) = mean(&cases);
        bar.println(format!("{} update {update}: {m:.2} ± {sd:.2} mm", run.display()));
        rows.push((m, sd, run, update, stem));
        bar.inc(1);
    }
    bar.finish_and_clear();
    rows.sort_by(|x, y| x.0.total_cmp(&y.0));
    println!(
        "## {} {} on the {} split ({} volumes × {} starts; random policy {random:.2} mm)\n",
        view.name(),
        if asr { "rl+asr" } else { "rl" },
        split.name(),
        phs.len(),
        a.protocol.starts
    );
    println!("| run | update | position error (mm) | ratio to random |\n|---|---|---|---|");
    for (m, sd, run, update, _) in &rows {
        println!("| {} | {update} | {m:.2} ± {sd:.2} | {:.3} |", run.display(), m / random);
    }
    if let Some(out) = &a.out {
        let best = &rows[0].4;
        std::fs::create_dir_all(out)?;
        for ext in ["safetensors", "yaml"] {
            std::fs::copy(best.with_extension(ext), out.join(&name).with_extension(ext))
                .with_context(|| format!("copying {}", best.display()))?;
        }
        eprintln!("copied {} to {}", best.display(), out.display());
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct RoiArgs {
    #[command(flatten)]
    pub source: Source,
    /// Training volumes to run episodes on (the study uses training data only).
    #[arg(long, default_value_t = 4)]
    pub volumes: usize,
    /// Episodes per volume and view.
    #[arg(long, default_value_t = 6)]
    pub episodes: usize,
    /// Probability of a random action instead of the supervised one.
    #[arg(long, default_value_t = 0.5)]
    pub explore: f64,
    /// 1 = the exact confidence map; 2 or more = the reduced-accuracy mode.
    #[arg(long, default_value_t = 1)]
    pub downsample: usize,
    #[arg(long, value_delimiter = ',', default_value = "psl,psap,tsp")]
    pub views: Vec<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "full")]
    pub size: String,
    /// Write roi_analysis.{md,yaml,png} here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn roi_analysis(a: RoiArgs) -> anyhow::Result<()> {
    use rl_policy::roi_study;
    if !(0.0..=1.0).contains(&a.explore) {
        bail!("--explore {} must be in [0, 1]", a.explore);
    }
    let views: Vec<StdView> = a.views.iter().map(|v| v.parse()).collect::<Result<_, _>>()?;
    let phs = a.source.phantoms(Split::Train, a.seed, size(&a.size)?, 0, a.volumes)?;
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(indicatif::ProgressStyle::with_template("{spinner} {msg}: {pos} steps ({per_sec})")?);
    let mut rows = vec![];
    for &view in &views {
        bar.set_message(view.name());
        let s = roi_study::collect(&phs, view, a.episodes, a.explore, a.downsample, a.seed, || bar.inc(1))
            .map_err(anyhow::Error::msg)?;
        rows.push(roi_study::analyse(view, &s));
    }
    bar.finish_and_clear();
    let table = roi_study::markdown(&rows);
    println!(
        "## ROI selection: ρ = 0.5ρ(R_nav, Δc) + 0.25ρ(−d, Δc) + 0.25ρ(−θ, Δc) ({} {} training volumes × {} episodes, explore {})\n",
        a.source.model,
        phs.len(),
        a.episodes,
        a.explore
    );
    println!("{table}");
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("roi_analysis.md"), &table)?;
        std::fs::write(dir.join("roi_analysis.yaml"), serde_yaml::to_string(&rows)?)?;
        roi_study::plot(&dir.join("roi_analysis.png"), &rows)?;
        eprintln!("wrote {}/roi_analysis.{{md,yaml,png}}", dir.display());
    }
    Ok(())
}

fn load_recognizer(stem: Option<&Path>, model: PhantomModel) -> anyhow::Result<view_recognizer::node::Recognizer> {
    let stem = match (stem, model) {
        (Some(s), _) => s.to_path_buf(),
        (None, PhantomModel::V2) => view_recognizer::train::shipped(view_recognizer::train::DEFAULT_WEIGHTS),
        (None, PhantomModel::V1) => bail!(
            "no recognizer is shipped for the v1 patients (retired 2026-12-24, models/view_recognizer/README.md); \
             pass --recognizer STEM"
        ),
    };
    let net = view_recognizer::model::Net::load(&stem, tch::Device::cuda_if_available())
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("view recognizer {}", stem.display()))?;
    Ok(view_recognizer::node::Recognizer::new(net, 150))
}

/// The summary rows as JSON (serde_yaml's JSON-compatible flow output is not JSON; write it by hand).
/// The Table III rows as JSON: mean and standard deviation of each measure.
fn results_json(rows: &[rl_policy::evaluate::Summary]) -> anyhow::Result<String> {
    #[derive(serde::Serialize)]
    struct Row<'a> {
        method: &'a str,
        view: &'a str,
        position_mm: [f64; 2],
        orientation_deg: [f64; 2],
        ssim: [f64; 2],
        reached: f64,
        cases: usize,
    }
    let rows: Vec<Row> = rows
        .iter()
        .map(|r| Row {
            method: &r.method,
            view: &r.view,
            position_mm: [r.d_mm.0, r.d_mm.1],
            orientation_deg: [r.theta_deg.0, r.theta_deg.1],
            ssim: [r.ssim.0, r.ssim.1],
            reached: r.reached,
            cases: r.cases,
        })
        .collect();
    Ok(serde_json::to_string_pretty(&rows)? + "\n")
}

/// Environment steps per second including the confidence map, against the same steps
/// without it, on one core.
pub fn bench_env(steps: usize) -> anyhow::Result<()> {
    let ph = Phantom::generate(&sim_probe::PhantomSpec::default()).map_err(anyhow::Error::msg)?;
    let mut rng = sim_probe::noise::Rng::new(1);
    let mut rate = |cfg: EnvConfig| -> anyhow::Result<f64> {
        let mut env = NavEnv::new(&ph, StdView::Psl, cfg).map_err(anyhow::Error::msg)?;
        env.reset(&mut rng);
        let t = Instant::now();
        for _ in 0..steps {
            let a = sim_probe::Action::ALL[(rng.next_u64() % 10) as usize];
            if env.step(a).1.end.is_some() {
                env.reset(&mut rng);
            }
        }
        Ok(steps as f64 / t.elapsed().as_secs_f64())
    };
    let exact = rate(EnvConfig { asr: true, ..Default::default() })?;
    // The same environment, eight of them stepped together: their maps in two batches of 4
    // (AVX2).
    let (batched, kernel) = {
        let count = confidence_map::batch::MAX_LANES;
        let mut rng2 = sim_probe::noise::Rng::new(2);
        let mut v =
            rl_policy::env::VecNavEnv::new(&ph, StdView::Psl, EnvConfig { asr: true, ..Default::default() }, count)
                .map_err(anyhow::Error::msg)?;
        for i in 0..count {
            v.reset(i, &mut rng2);
        }
        let rounds = steps.div_ceil(count);
        let t = Instant::now();
        for _ in 0..rounds {
            let acts: Vec<_> = (0..count).map(|_| sim_probe::Action::ALL[(rng2.next_u64() % 10) as usize]).collect();
            for (i, (_, info)) in v.step(&acts).iter().enumerate() {
                if info.end.is_some() {
                    v.reset(i, &mut rng2);
                }
            }
        }
        ((rounds * count) as f64 / t.elapsed().as_secs_f64(), v.kernel_name())
    };
    let fast = rate(EnvConfig { asr: true, confidence_downsample: 2, obs_size: 75, ..Default::default() })?;
    let none = rate(EnvConfig { asr: false, ..Default::default() })?;
    println!("navigation environment steps/s, one core, full phantom, random actions");
    println!("| environment | steps/s | vs without the shadow term |\n|---|---|---|");
    println!("| exact confidence map (paper) | {exact:.0} | {:.2} |", exact / none);
    println!(
        "| exact map, {} environments in lockstep (`VecNavEnv`, maps batched: {kernel}) | {batched:.0} | {:.2} |",
        confidence_map::batch::MAX_LANES,
        batched / none
    );
    println!("| reduced-accuracy ×2 map, 75 × 75 obs (cpu preset) | {fast:.0} | {:.2} |", fast / none);
    println!("| baseline: no confidence map | {none:.0} | 1.00 |");
    println!("batched / one environment, both with the exact map: {:.2}×", batched / exact);
    Ok(())
}

/// SonoQNet forward latency, 1 × 4 × S × S on the CPU, for the paper and cpu nets.
pub fn bench_policy(reps: usize, threads: i32) -> anyhow::Result<()> {
    use rl_policy::sonoqnet::{NetConfig, SonoQNet, to_input};
    tch::set_num_threads(threads);
    let mut res = vec![];
    for (name, cfg, frozen) in [
        ("paper (150 × 150, width 16), frozen: BN folded, NHWC (as deployed)", NetConfig::paper(), true),
        ("paper, training form: BN layers, NCHW (baseline)", NetConfig::paper(), false),
        ("cpu (75 × 75, width 8), frozen", DqnConfig::cpu(true).net, true),
    ] {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let net = SonoQNet::new(&vs.root(), cfg).map_err(anyhow::Error::msg)?;
        let fnet = net.freeze();
        let obs = vec![128u8; 4 * cfg.input * cfg.input];
        let run = || {
            let x = to_input(&obs, 1, cfg.input, tch::Device::Cpu);
            if frozen { fnet.forward(&x, None) } else { tch::no_grad(|| net.forward_t(&x, None, false)) }
        };
        for _ in 0..5 {
            let _ = run();
        }
        let mut ms: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                let q = run();
                std::hint::black_box(f64::try_from(q.sum(tch::Kind::Float)).unwrap_or(0.0));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        res.push((name, ms[ms.len() / 2], ms[(ms.len() * 99 / 100).min(ms.len() - 1)]));
    }
    println!("SonoQNet forward, batch 1, CPU, {threads} thread(s)");
    println!("| net | median ms | p99 ms |\n|---|---|---|");
    for (n, m, p) in &res {
        println!("| {n} | {m:.2} | {p:.2} |");
    }
    println!("paper net, training form / frozen: {:.2}×", res[1].1 / res[0].1);
    println!("ratio paper / cpu (both frozen): {:.1}×", res[0].1 / res[2].1);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{Suffixes, rl_method};

    #[test]
    fn rl_methods_take_the_checks_only_after_the_recognizer() {
        let k = |lc, ml, fp| Suffixes { lc, ml, fp };
        assert_eq!(rl_method("rl+asr"), Some(("rl+asr", k(false, false, false))));
        assert_eq!(rl_method("rl+asr+dl+lc"), Some(("rl+asr+dl", k(true, false, false))));
        assert_eq!(rl_method("rl+dl+ml"), Some(("rl+dl", k(false, true, false))));
        assert_eq!(rl_method("rl+asr+dl+lc+ml"), Some(("rl+asr+dl", k(true, true, false))));
        assert_eq!(rl_method("rl+asr+dl+ml+lc"), Some(("rl+asr+dl", k(true, true, false))));
        assert_eq!(rl_method("rl+asr+dl+fp"), Some(("rl+asr+dl", k(false, false, true))));
        assert_eq!(rl_method("rl+asr+dl+lc+ml+fp"), Some(("rl+asr+dl", k(true, true, true))));
        for bad in [
            "rl+asr+ml",
            "rl+lc",
            "rl+fp",
            "rl+asr+dl+ml+ml",
            "rl+asr+dl+lc+lc",
            "rl+asr+dl+fp+fp",
            "random+ml",
            "",
            "+ml",
        ] {
            assert_eq!(rl_method(bad), None, "{bad}");
        }
    }
}

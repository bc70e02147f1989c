//! `sononav train-recognizer`, `sononav evaluate-recognizer` and `sononav bench recognizer`.

use anyhow::{Context, bail};
use sim_probe::benchmark::Split;
use sim_probe::{ImagingParams, PhantomSize};
use std::path::{Path, PathBuf};
use view_recognizer::dataset::{Dataset, Protocol, build_volumes};
use view_recognizer::metrics::Confusion;
use view_recognizer::model::Net;
use view_recognizer::train::{self, TrainConfig};

#[derive(clap::Args)]
pub struct DataArgs {
    /// Benchmark seed (the volumes are generated from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Phantom resolution: full (0.5 mm, the paper's) or small (1 mm, quick checks).
    #[arg(long, default_value = "full")]
    pub size: String,
    /// Where built datasets are cached (git-ignored).
    #[arg(long, default_value = "data/recognizer")]
    pub cache: PathBuf,
    /// The virtual-patient model: v2 (the shipped models') or v1 (the old geometric phantom).
    #[arg(long, default_value = "v2")]
    pub model: String,
    /// Where v2 volumes are cached.
    #[arg(long, default_value = "data/cache")]
    pub phantom_cache: PathBuf,
}

impl DataArgs {
    fn patients(&self) -> anyhow::Result<view_recognizer::dataset::Patients> {
        Ok(view_recognizer::dataset::Patients {
            model: self.model.parse().map_err(anyhow::Error::msg)?,
            cache: self.phantom_cache.clone(),
        })
    }
    fn size(&self) -> anyhow::Result<PhantomSize> {
        match self.size.as_str() {
            "full" => Ok(PhantomSize::Full),
            "small" => Ok(PhantomSize::Small),
            s => bail!("--size {s:?}: full or small"),
        }
    }
}

#[derive(clap::Args)]
pub struct TrainArgs {
    /// cpu (small backbone, minutes here) or paper (VGG-16, SGD, 50 epochs: a GPU job).
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Without multi-scale fusion (the full image in all three channels), for the ablation.
    #[arg(long)]
    pub no_msf: bool,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub epochs: Option<usize>,
    /// The small backbone's pooled map before the head, N × N cells (cpu preset: 4; 1 is
    /// global average pooling).
    #[arg(long)]
    pub grid: Option<i64>,
    /// Augmentation: the largest crop shift in pixels (cpu preset: 8).
    #[arg(long)]
    pub shift_jitter: Option<f64>,
    /// Augmentation: the largest zoom, as a fraction (cpu preset: 0.1).
    #[arg(long)]
    pub zoom_jitter: Option<f64>,
    /// Augmentation: the largest gain change, as a fraction (cpu preset: 0.3).
    #[arg(long)]
    pub gain_jitter: Option<f64>,
    /// Training subjects held out to validate on, comma-separated; `none` to validate on new
    /// sessions of the training subjects (the intra-subject volumes); or `select` to train on
    /// all 14 training subjects and validate on the 8 held-out subjects policies are chosen on
    /// (cpu preset: 11,12,13; paper preset: none).
    #[arg(long)]
    pub holdout_subjects: Option<String>,
    /// Keep the last epoch instead of the best validation epoch (the cpu preset keeps the best).
    #[arg(long)]
    pub keep_last: bool,
    /// Stop after N epochs without a better validation F1 (cpu preset: 4).
    #[arg(long)]
    pub patience: Option<usize>,
    /// Add N look-alike backgrounds per site and training volume: each view one vertebral
    /// pitch up and down the spine and (PSL, PSAP) the other side's site (default 0, the paper).
    #[arg(long, value_name = "N")]
    pub hard_negatives: Option<usize>,
    /// Also train on N further subjects, one volume each (the benchmark's `extra` split,
    /// never tested or validated on; beyond the paper's 14). Default 0.
    #[arg(long, value_name = "N")]
    pub extra_subjects: Option<usize>,
    /// After training, choose the background logit offset on the validation set
    /// (`view_recognizer::train::calibrate_background`) and store it with the model.
    #[arg(long)]
    pub calibrate: bool,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// libtorch threads (default: all cores).
    #[arg(long)]
    pub threads: Option<i32>,
    /// ImageNet VGG-16 weights (torchvision names, safetensors) for the paper preset.
    #[arg(long)]
    pub imagenet: Option<PathBuf>,
    #[command(flatten)]
    pub data: DataArgs,
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Model stem (`STEM.yaml` + `STEM.safetensors`); default: the shipped v2 weights without MSF (`v2_cpu_nomsf`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Test set: inter (unseen subjects, the default) or intra (new sessions).
    #[arg(long, default_value = "inter")]
    pub setting: String,
    /// Write metrics.json, confusion.md and confusion.png here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also split the backgrounds into look-alikes (SSIM with a view's reference above the
    /// protocol's positive threshold, 0.5) and the rest, and score each part.
    #[arg(long)]
    pub look_alikes: bool,
    /// Also rebuild the test volumes with their poses and say where the backgrounds called a
    /// view lie: their offset from that view's goal in the anatomy (along the spine, across
    /// it, yaw) and its class (another level, the other side, other); with --out also
    /// false_views.md and false_views.csv.
    #[arg(long)]
    pub false_views: bool,
    /// First choose the net's background logit offset on this split (e.g. select: the 8
    /// held-out subjects, never trained or tested on), then score with it; with --out the
    /// calibrated weights are written there too (model.{yaml,safetensors}).
    #[arg(long, value_name = "SPLIT")]
    pub calibrate_on: Option<String>,
    #[command(flatten)]
    pub data: DataArgs,
}

/// Background samples kept per test volume: the training protocol's seeded random subset of
/// the ~8 000 candidates, so train and test sets are drawn alike.
pub const TEST_BACKGROUND_CAP: usize = view_recognizer::dataset::BACKGROUND_CAP;

fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// Builds (or loads from the cache) a split's dataset, with a progress bar.
pub fn dataset(split: Split, data: &DataArgs, cap: Option<usize>) -> anyhow::Result<Dataset> {
    dataset_with(split, data, cap, &Protocol::default())
}

/// [`dataset`] with a protocol of its own (e.g. with hard negatives).
pub fn dataset_with(split: Split, data: &DataArgs, cap: Option<usize>, protocol: &Protocol) -> anyhow::Result<Dataset> {
    dataset_of(split, None, 0, data, cap, protocol)
}

/// [`dataset_with`] on the first `take` volumes of a split (all with None), whose samples
/// get volume indices from `first_index` on.
pub fn dataset_of(
    split: Split,
    take: Option<usize>,
    first_index: u16,
    data: &DataArgs,
    cap: Option<usize>,
    protocol: &Protocol,
) -> anyhow::Result<Dataset> {
    let protocol = *protocol;
    let imaging = ImagingParams::default();
    let size = data.size()?;
    let patients = data.patients()?;
    // v1's keys stay as they were, so its cached sets stay valid.
    let model = match patients.model {
        sim_probe::PhantomModel::V1 => String::new(),
        m => format!("{m:?}{}", sim_probe::v2::VERSION),
    };
    let mut key = format!(
        "{split:?}{}{size:?}{cap:?}{}{}{model}",
        data.seed,
        serde_yaml::to_string(&protocol)?,
        serde_yaml::to_string(&imaging)?
    );
    // Whole splits from index 0 keep the keys they had, so their cached sets stay valid.
    if take.is_some() || first_index != 0 {
        key += &format!("take{take:?}from{first_index}");
    }
    let file = data.cache.join(format!(
        "{}{}_seed{}_{}_{:016x}.bin",
        if model.is_empty() { String::new() } else { format!("{}_", data.model) },
        split.name(),
        data.seed,
        data.size,
        fnv(&key)
    ));
    if file.exists() {
        match Dataset::load(&file) {
            Ok(ds) => {
                eprintln!("{} set: {} (cached in {})", split.name(), counts(&ds), file.display());
                return Ok(ds);
            }
            Err(e) => eprintln!("rebuilding the cache: {e}"),
        }
    }
    let specs: Vec<_> = sim_probe::benchmark::volumes_of(patients.model, split, data.seed, size)
        .into_iter()
        .take(take.unwrap_or(usize::MAX))
        .collect();
    let n = specs.len();
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} volumes ({eta})")?.progress_chars("=> "),
    );
    bar.set_message(format!("building the {} set", split.name()));
    let ds = build_volumes(&specs, first_index, data.seed, &patients, &protocol, &imaging, cap, |d, _| {
        bar.set_position(d as u64)
    })
    .map_err(anyhow::Error::msg)?;
    bar.finish_and_clear();
    std::fs::create_dir_all(&data.cache).with_context(|| format!("creating {}", data.cache.display()))?;
    ds.save(&file).with_context(|| format!("writing {}", file.display()))?;
    eprintln!("{} set: {} (cached in {})", split.name(), counts(&ds), file.display());
    Ok(ds)
}

fn counts(ds: &Dataset) -> String {
    let c = ds.counts();
    format!("{} images — PSL {}, PSAP {}, TSP {}, background {}", ds.len(), c[0], c[1], c[2], c[3])
}

/// `11,12,13` → the training subjects 11, 12, 13; `none` → none.
fn parse_subjects(s: &str) -> anyhow::Result<Vec<u32>> {
    if s == "none" {
        return Ok(vec![]);
    }
    let v = s
        .split(',')
        .map(|t| t.trim().parse::<u32>().with_context(|| format!("--holdout-subjects {s:?}: {t:?} is not a subject")))
        .collect::<anyhow::Result<Vec<u32>>>()?;
    let max = sim_probe::benchmark::TRAIN_SUBJECTS;
    if let Some(b) = v.iter().find(|&&k| k >= max) {
        bail!("--holdout-subjects: subject {b} is not a training subject (0…{})", max - 1);
    }
    if v.len() as u32 >= max {
        bail!("--holdout-subjects: at least one training subject must be left to train on");
    }
    Ok(v)
}

fn preset(name: &str, msf: bool) -> anyhow::Result<TrainConfig> {
    match name {
        "cpu" => Ok(TrainConfig::cpu(msf)),
        "paper" => Ok(TrainConfig::paper(msf)),
        p => bail!("--preset {p:?}: cpu or paper"),
    }
}

pub fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    if let Some(t) = a.threads {
        if t < 1 {
            bail!("--threads must be ≥ 1");
        }
        tch::set_num_threads(t);
    }
    let mut cfg = preset(&a.preset, !a.no_msf)?;
    if let Some(e) = a.epochs {
        cfg.epochs = e;
    }
    if let Some(g) = a.grid {
        cfg.model.grid = g;
    }
    if let Some(j) = a.shift_jitter {
        cfg.shift_jitter = j;
    }
    if let Some(j) = a.zoom_jitter {
        cfg.zoom_jitter = j;
    }
    if let Some(j) = a.gain_jitter {
        cfg.gain_jitter = j;
    }
    if let Some(h) = &a.holdout_subjects {
        cfg.validate_on_select = h == "select";
        cfg.holdout_subjects = if cfg.validate_on_select { vec![] } else { parse_subjects(h)? };
    }
    if a.keep_last {
        cfg.keep_best = false;
    }
    if let Some(p) = a.patience {
        cfg.patience = Some(p);
    }
    if let Some(n) = a.hard_negatives {
        cfg.hard_negatives = n;
    }
    if let Some(n) = a.extra_subjects {
        cfg.extra_subjects = n;
    }
    let extra = sim_probe::benchmark::EXTRA_SUBJECTS.len();
    if cfg.extra_subjects > extra {
        bail!("--extra-subjects {}: the benchmark has {extra} further subjects", cfg.extra_subjects);
    }
    cfg.calibrate_background |= a.calibrate;
    cfg.validate().map_err(anyhow::Error::msg)?;
    let protocol = Protocol { hard_negatives: cfg.hard_negatives, ..Protocol::default() };
    let mut all = dataset_with(Split::Train, &a.data, cfg.background_cap, &protocol)?;
    // The training split's volumes are indices 0…24; the further subjects follow them, so a
    // subject held out below is always one of the 14.
    let n_train = sim_probe::benchmark::volumes(Split::Train, a.data.seed, a.data.size()?).len();
    if cfg.extra_subjects > 0 {
        let more =
            dataset_of(Split::Extra, Some(cfg.extra_subjects), n_train as u16, &a.data, cfg.background_cap, &protocol)?;
        eprintln!("further subjects: {} of the extra split, {}", cfg.extra_subjects, counts(&more));
        all.append(more);
    }
    // The benchmark's unseen subjects stay for the test; validation is on held-out training
    // subjects, or else on new sessions of the training subjects.
    let (train_set, val, val_name) = if cfg.validate_on_select {
        let v = dataset(Split::Select, &a.data, cfg.background_cap)?;
        eprintln!("validation: the 8 held-out select subjects, {}", counts(&v));
        (all, v, "select: 8 held-out subjects".to_string())
    } else if cfg.holdout_subjects.is_empty() {
        (all, dataset(Split::Intra, &a.data, cfg.background_cap)?, "intra: new sessions".to_string())
    } else {
        let subject: Vec<u32> = sim_probe::benchmark::volumes(Split::Train, a.data.seed, a.data.size()?)
            .iter()
            .map(|s| s.subject)
            .collect();
        let held = |v: u16| subject.get(v as usize).is_some_and(|s| cfg.holdout_subjects.contains(s));
        let (t, v) = (all.select(|v| !held(v)), all.select(held));
        eprintln!("held out for validation: subjects {:?}, {}", cfg.holdout_subjects, counts(&v));
        (t, v, format!("held-out subjects {:?}", cfg.holdout_subjects))
    };
    eprintln!(
        "training {:?} (input {}, MSF {}) on {} images, {} epochs; validation: {val_name}",
        cfg.model.arch,
        cfg.model.input,
        cfg.model.msf,
        train_set.len(),
        cfg.epochs
    );
    let (net, logs) = train::train(&cfg, &train_set, &val, &a.out, a.resume, a.imagenet.as_deref(), true)
        .map_err(anyhow::Error::msg)?;
    std::fs::write(a.out.join("train_config.yaml"), serde_yaml::to_string(&cfg)?)?;
    eprintln!("{} parameters; weights in {}", net.parameters(), a.out.join("model.safetensors").display());
    if let Some(l) = logs.last() {
        eprintln!(
            "last epoch: loss {:.4}, train accuracy {:.3}, validation ({val_name}) macro F1 {:.3}",
            l.loss, l.accuracy, l.val_macro_f1
        );
    }
    let test = dataset(Split::Inter, &a.data, Some(TEST_BACKGROUND_CAP))?;
    let c = train::confusion(&net, &test);
    report(&c, "inter-subject test set", Some(&a.out))?;
    Ok(())
}

pub fn evaluate_cmd(a: EvalArgs) -> anyhow::Result<()> {
    let split: Split = a.setting.parse().map_err(anyhow::Error::msg)?;
    if split == Split::Train {
        bail!("--setting train: evaluate on intra or inter");
    }
    let stem = a.weights.clone().unwrap_or_else(|| train::shipped(train::DEFAULT_WEIGHTS));
    let mut net = Net::load(&stem, tch::Device::cuda_if_available()).map_err(anyhow::Error::msg)?;
    if let Some(c) = &a.calibrate_on {
        let on: Split = c.parse().map_err(anyhow::Error::msg)?;
        if on == split || matches!(on, Split::Intra | Split::Inter | Split::Population) {
            bail!("--calibrate-on {c}: calibrate on held-out data (select or val), not on a test set");
        }
        let cal = train::calibrate_background(&net, &dataset(on, &a.data, Some(TEST_BACKGROUND_CAP))?);
        eprintln!(
            "background logit offset {:+.2} chosen on {} (macro F1 there {:.3} → {:.3})",
            cal.offset,
            on.name(),
            cal.f1_before,
            cal.f1_after
        );
        net.config.background_logit = cal.offset;
        if let Some(out) = &a.out {
            std::fs::create_dir_all(out)?;
            net.save(&out.join("model")).map_err(anyhow::Error::msg)?;
        }
    }
    let test = dataset(split, &a.data, Some(TEST_BACKGROUND_CAP))?;
    let c = train::confusion(&net, &test);
    report(&c, &format!("{} test set, {} (MSF {})", split.name(), stem.display(), net.config.msf), a.out.as_deref())?;
    if a.look_alikes {
        look_alikes(&net, &test, split, &a.data)?;
    }
    if a.false_views {
        false_views(&net, split, &a.data, a.out.as_deref())?;
    }
    Ok(())
}

/// Where the backgrounds the net calls a view lie, relative to that view's goal: the test
/// volumes are rebuilt as the test set was built (same protocol, cap and seeds), with poses.
fn false_views(net: &Net, split: Split, data: &DataArgs, out: Option<&Path>) -> anyhow::Result<()> {
    use rl_policy::evaluate::{EndClass, median, outcome_on};
    use std::fmt::Write as _;
    use view_recognizer::Class;
    let patients = data.patients()?;
    let specs = sim_probe::benchmark::volumes_of(patients.model, split, data.seed, data.size()?);
    let imaging = ImagingParams::default();
    let mut csv =
        String::from("volume,subject,predicted,class,along_mm,lateral_mm,yaw_deg,position_mm,orientation_deg\n");
    // Per predicted view: (backgrounds called it, per end class).
    let mut by = [(0usize, [0usize; EndClass::ALL.len()]); 3];
    let mut along: [Vec<f64>; 3] = Default::default();
    let bar = indicatif::ProgressBar::new(specs.len() as u64);
    for (i, spec) in specs.iter().enumerate() {
        let ph = sim_probe::Phantom::generate_cached(spec, &patients.cache).map_err(anyhow::Error::msg)?;
        let (ds, poses) = view_recognizer::dataset::build_volume_posed(
            &ph,
            &Protocol::default(),
            &imaging,
            Some(TEST_BACKGROUND_CAP),
            i as u16,
            data.seed,
        );
        for (k, p) in train::predict(net, &ds, 64).into_iter().enumerate() {
            let Some(view) = p.view() else { continue };
            if ds.labels[k] != Class::Background {
                continue;
            }
            let (off, class) = outcome_on(&ph, view, &poses[k]);
            let (d, t) = poses[k].distance(&ph.view(view));
            let v = view as usize;
            by[v].0 += 1;
            by[v].1[EndClass::ALL.iter().position(|c| *c == class).expect("a class")] += 1;
            along[v].push(off.along_mm);
            writeln!(
                csv,
                "{i},{},{},{},{:.2},{:.2},{:.2},{:.2},{:.2}",
                spec.subject,
                p.name(),
                class.name(),
                off.along_mm,
                off.lateral_mm,
                off.yaw_deg,
                d * 1000.0,
                t.to_degrees()
            )?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut md = format!(
        "## Backgrounds called a view, {} test set: where they lie from that view's goal\n\n\
         Classes as `sononav evaluate`'s end classes (`rl_policy::evaluate::EndClass`): another level is within a quarter \
         pitch of a whole number of pitches along the spine and within 7.5 mm across it.\n\n\
         | called | backgrounds | another level | the other side | other | median along, cranial + (mm) | median \\|along\\| (mm) |\n|---|---|---|---|---|---|---|\n",
        split.name()
    );
    let col = |c: EndClass| EndClass::ALL.iter().position(|x| *x == c).expect("a class");
    for v in [sim_probe::StdView::Psl, sim_probe::StdView::Psap, sim_probe::StdView::Tsp] {
        let (n, c) = by[v as usize];
        let pct = |k: usize| format!("{k} ({:.0} %)", 100.0 * k as f64 / n.max(1) as f64);
        let a = &along[v as usize];
        let other = n - c[col(EndClass::WrongLevel)] - c[col(EndClass::MirrorSide)];
        writeln!(
            md,
            "| {} | {n} | {} | {} | {} | {:+.1} | {:.1} |",
            Class::from(v).name(),
            pct(c[col(EndClass::WrongLevel)]),
            pct(c[col(EndClass::MirrorSide)]),
            pct(other),
            median(a.clone()),
            median(a.iter().map(|x| x.abs()).collect())
        )?;
    }
    println!("{md}");
    if let Some(out) = out {
        std::fs::create_dir_all(out)?;
        std::fs::write(out.join("false_views.md"), &md)?;
        std::fs::write(out.join("false_views.csv"), &csv)?;
        eprintln!("wrote {}/false_views.{{md,csv}}", out.display());
    }
    Ok(())
}

/// Backgrounds that look like a view: the phantom's vertebrae repeat at one pitch, so a pose one
/// level away from a view can match its reference as well as the view's own samples do.
fn look_alikes(net: &Net, test: &Dataset, split: Split, data: &DataArgs) -> anyhow::Result<()> {
    use view_recognizer::Class;
    let threshold = Protocol::default().ssim_min;
    let LookAlikeImages { refs, shifted, explicit, explicit_kind } = look_alike_images(split, data)?;
    let pred = train::predict(net, test, 64);
    // Predictions of the look-alike backgrounds; `rest` scores everything else.
    let (mut alike, mut rest) = ([0u64; 4], Confusion::default());
    let mut alike_of = [0usize; 3];
    for i in 0..test.len() {
        let (t, p) = (test.labels[i], pred[i]);
        if t != Class::Background {
            rest.add(t, p);
            continue;
        }
        let img = test.image(i);
        let best = refs[test.volume[i] as usize]
            .iter()
            .map(|r| sim_probe::ssim::ssim(r, img, test.size, test.size))
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("three views");
        if best.1 > threshold {
            alike_of[best.0] += 1;
            alike[p as usize] += 1;
        } else {
            rest.add(t, p);
        }
    }
    let r = rest.m[Class::Background as usize];
    // (backgrounds, of them predicted as a view) for the look-alikes and the others.
    let split_counts = |row: &[u64; 4]| (row.iter().sum::<u64>(), row[..3].iter().sum::<u64>());
    let ((na, va), (nr, vr)) = (split_counts(&alike), split_counts(&r));
    let pct = |v: u64, n: u64| 100.0 * v as f64 / n.max(1) as f64;
    println!("## Backgrounds that look like a view (SSIM with its reference > {threshold})\n");
    println!(
        "{na} of {} backgrounds are look-alikes (of PSL {}, PSAP {}, TSP {}); predicted as a view: {va} of them ({:.1} %), {vr} of the other {nr} ({:.1} %).\n",
        na + nr,
        alike_of[0],
        alike_of[1],
        alike_of[2],
        pct(va, na),
        pct(vr, nr),
    );
    println!("| view | SSIM with the reference, moved ½ pitch along the spine | moved 1 pitch |\n|---|---|---|");
    for (k, v) in ["PSL", "PSAP", "TSP"].iter().enumerate() {
        let [h, o] = shifted[k];
        println!("| {v} | {:.2}–{:.2} | {:.2}–{:.2} |", h.0, h.1, o.0, o.1);
    }
    println!();
    println!(
        "macro F1 with the look-alikes left out (dropped, like the protocol's 10–20 mm band): {:.3}\n",
        rest.macro_scores().f1
    );
    println!("{}", rest.markdown());
    own_look_alikes(net, test, &explicit, &explicit_kind);
    Ok(())
}

/// The references and look-alikes of the test volumes.
struct LookAlikeImages {
    /// Each test volume's reference image per view.
    refs: Vec<[Vec<u8>; 3]>,
    /// Per view, (min, max) SSIM of the reference with the view moved ½ and 1 pitch along the spine.
    shifted: [[(f64, f64); 2]; 3],
    /// Backgrounds at each view's look-alike sites, and which site each is.
    explicit: Dataset,
    explicit_kind: Vec<(sim_probe::StdView, view_recognizer::dataset::LookAlike)>,
}

fn look_alike_images(split: Split, data: &DataArgs) -> anyhow::Result<LookAlikeImages> {
    use view_recognizer::Class;
    let imaging = ImagingParams::default();
    let patients = data.patients()?;
    let specs = sim_probe::benchmark::volumes_of(patients.model, split, data.seed, data.size()?);
    let mut refs = vec![];
    // SSIM of each view with itself moved half a pitch and one pitch along the spine.
    let mut shifted = [[(f64::INFINITY, f64::NEG_INFINITY); 2]; 3];
    // The explicit look-alikes: each view one level up and down and on the other side.
    let mut explicit = Dataset { size: imaging.width, ..Default::default() };
    let mut explicit_kind = vec![];
    let protocol = Protocol::default();
    for (vi, spec) in specs.iter().enumerate() {
        let ph = sim_probe::Phantom::generate_cached(spec, &patients.cache).map_err(anyhow::Error::msg)?;
        let slicer = sim_probe::Slicer::new(&ph.volume);
        for (v, kind, p) in view_recognizer::dataset::look_alike_poses(&ph, 5, 0x7e57 ^ vi as u64) {
            if protocol.label(&p, &ph.views, |_| 1.0) == Some(Class::Background) {
                explicit.push(&slicer.slice(&p, &imaging), Class::Background, vi as u16);
                explicit_kind.push((v, kind));
            }
        }
        let kin = sim_probe::ProbeKinematics::new(ph.skin.clone());
        let r = ph.reference_images(&slicer, &imaging).map(|(_, img)| img);
        for (k, (_, pose)) in ph.views.iter().enumerate() {
            for (j, f) in [0.5, 1.0].into_iter().enumerate() {
                for sign in [-1.0, 1.0] {
                    let (dx, dy) = ph.from_anatomy(0.0, sign * f * ph.anatomy.pitch);
                    let mut q = *pose;
                    q.translation[0] += dx / 1000.0;
                    q.translation[1] += dy / 1000.0;
                    let img = slicer.slice(&kin.on_skin(&q), &imaging);
                    let s = sim_probe::ssim::ssim(&r[k], &img, imaging.width, imaging.height);
                    let e = &mut shifted[k][j];
                    *e = (e.0.min(s), e.1.max(s));
                }
            }
        }
        refs.push(r);
    }
    Ok(LookAlikeImages { refs, shifted, explicit, explicit_kind })
}

/// Each view's look-alikes: how many the net calls that view (a false positive) or any view,
/// and each view's precision with them added to the test set.
fn own_look_alikes(
    net: &Net,
    test: &Dataset,
    explicit: &Dataset,
    explicit_kind: &[(sim_probe::StdView, view_recognizer::dataset::LookAlike)],
) {
    use view_recognizer::Class;
    let pct = |v: u64, n: u64| 100.0 * v as f64 / n.max(1) as f64;
    // Each view's look-alikes: how many the net calls that view (a false positive) or any view.
    let pred_x = train::predict(net, explicit, 64);
    println!("## The views' own look-alikes ({} images: 5 per site and test volume)\n", explicit.len());
    println!("| view | look-alike | images | predicted as the view | as any view |\n|---|---|---|---|---|");
    let kinds = [
        (view_recognizer::dataset::LookAlike::Level(1), "one level cranial"),
        (view_recognizer::dataset::LookAlike::Level(-1), "one level caudal"),
        (view_recognizer::dataset::LookAlike::Mirror, "other side"),
    ];
    let mut fp = [0u64; 3];
    for v in sim_probe::StdView::ALL {
        for (kind, name) in kinds {
            let idx: Vec<usize> = (0..explicit.len()).filter(|&i| explicit_kind[i] == (v, kind)).collect();
            if idx.is_empty() {
                continue;
            }
            let own = idx.iter().filter(|&&i| pred_x[i] == Class::from(v)).count();
            let any = idx.iter().filter(|&&i| pred_x[i] != Class::Background).count();
            println!(
                "| {} | {name} | {} | {own} ({:.0} %) | {any} ({:.0} %) |",
                v.name(),
                idx.len(),
                pct(own as u64, idx.len() as u64),
                pct(any as u64, idx.len() as u64)
            );
        }
    }
    for &p in &pred_x {
        if p != Class::Background {
            fp[p as usize] += 1;
        }
    }
    // Precision of each view on the test set, and with the explicit look-alikes added to it.
    let full = train::confusion(net, test);
    println!("\n| class | precision (test set) | precision with the look-alikes |\n|---|---|---|");
    for (k, fp_k) in fp.iter().enumerate() {
        let col: u64 = (0..4).map(|t| full.m[t][k]).sum();
        let tp = full.m[k][k];
        println!(
            "| {} | {:.3} | {:.3} |",
            Class::ALL[k].name(),
            tp as f64 / col.max(1) as f64,
            tp as f64 / (col + fp_k).max(1) as f64
        );
    }
    println!();
}

fn report(c: &Confusion, what: &str, out: Option<&Path>) -> anyhow::Result<()> {
    let m = c.macro_scores();
    println!("## {what}\n");
    println!("| class | precision | recall | F1 |\n|---|---|---|---|");
    for (k, cl) in view_recognizer::Class::ALL.iter().enumerate() {
        let s = c.class(k);
        println!("| {} | {:.3} | {:.3} | {:.3} |", cl.name(), s.precision, s.recall, s.f1);
    }
    println!("| **macro** | {:.3} | {:.3} | **{:.3}** |\n", m.precision, m.recall, m.f1);
    println!("{}", c.markdown());
    println!("accuracy {:.3} over {} images", c.accuracy(), c.total());
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        let json = serde_json::json!({
            "macro": { "precision": m.precision, "recall": m.recall, "f1": m.f1 },
            "accuracy": c.accuracy(),
            "confusion": c.m,
        });
        let json = serde_json::to_string_pretty(&json)? + "\n";
        std::fs::write(dir.join("metrics.json"), json)?;
        std::fs::write(dir.join("confusion.md"), c.markdown())?;
        c.png(&dir.join("confusion.png"), 64)?;
        eprintln!("wrote {}/{{metrics.json, confusion.md, confusion.png}}", dir.display());
    }
    Ok(())
}

/// Per-image latency of the node's path (MSF + forward, one thread) for a model, against
/// the paper's VGG-16 on the same images.
pub fn bench(weights: Option<PathBuf>, reps: usize, threads: i32) -> anyhow::Result<()> {
    use view_recognizer::model::{Arch, ModelConfig};
    use view_recognizer::node::Recognizer;
    tch::set_num_threads(threads);
    let stem = weights.unwrap_or_else(|| train::shipped(train::DEFAULT_WEIGHTS));
    let ours = Net::load(&stem, tch::Device::Cpu).map_err(anyhow::Error::msg)?;
    let vgg = Net::new(
        ModelConfig { arch: Arch::Vgg16, input: 150, msf: true, width: 0, grid: 1, background_logit: 0.0 },
        tch::Device::Cpu,
    )
    .map_err(anyhow::Error::msg)?;
    let spec =
        sim_probe::PhantomSpec { size: PhantomSize::Small, model: sim_probe::PhantomModel::V2, ..Default::default() };
    let ph = sim_probe::Phantom::generate(&spec).map_err(anyhow::Error::msg)?;
    let imaging = ImagingParams::default();
    let slicer = sim_probe::Slicer::new(&ph.volume);
    let images: Vec<Vec<u8>> = ph.views.iter().map(|(_, p)| slicer.slice(p, &imaging)).collect();
    let time = |rec: &mut Recognizer, n: usize| {
        for img in &images {
            rec.probabilities(img, 150, 150); // warm-up
        }
        let mut ms: Vec<f64> = (0..n)
            .map(|i| {
                let t = std::time::Instant::now();
                std::hint::black_box(rec.probabilities(&images[i % images.len()], 150, 150));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        (ms[ms.len() / 2], ms[(ms.len() * 99 / 100).min(ms.len() - 1)])
    };
    let params = (ours.parameters(), vgg.parameters());
    let cfg = ours.config.clone();
    let (m, p99) = time(&mut Recognizer::new(ours, 150), reps);
    let (vm, vp99) = time(&mut Recognizer::new(vgg, 150), reps.div_ceil(10).max(3));
    println!("view recognizer, 150×150 mono8 → 4 probabilities (MSF + forward), {threads} thread(s), CPU");
    println!("| model | parameters | median ms | p99 ms |\n|---|---|---|---|");
    println!(
        "| {} ({:?}, input {}, MSF {}) | {} | {m:.2} | {p99:.2} |",
        stem.display(),
        cfg.arch,
        cfg.input,
        cfg.msf,
        params.0,
    );
    println!("| baseline: VGG-16 (paper preset, input 150) | {} | {vm:.2} | {vp99:.2} |", params.1);
    println!("ratio VGG-16 / ours: {:.1}×", vm / m);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_subjects;

    #[test]
    fn holdout_subjects_parse_and_bad_lists_are_refused() {
        assert_eq!(parse_subjects("11,12, 13").expect("valid"), vec![11, 12, 13]);
        assert!(parse_subjects("none").expect("valid").is_empty());
        let e = parse_subjects("14").expect_err("14 is an unseen subject").to_string();
        assert!(e.contains("not a training subject"), "{e}");
        assert!(parse_subjects("1,x").is_err());
        assert!(parse_subjects("").is_err());
        let all: Vec<String> = (0..14).map(|k| k.to_string()).collect();
        assert!(parse_subjects(&all.join(",")).is_err(), "nothing left to train on");
    }
}

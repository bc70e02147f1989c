//! Training and evaluation of the recognizer: presets, mini-batches of MSF inputs, a progress
//! bar, a CSV log, per-epoch checkpoints with resume, and the test-set confusion matrix.

use crate::dataset::Dataset;
use crate::metrics::Confusion;
use crate::model::{Arch, ModelConfig, Net};
use crate::{Class, msf};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor, nn};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Optimizer {
    Sgd,
    Adam,
}

/// The cpu preset's validation subjects: the three training subjects with one session each
/// (their 3 of the 25 training volumes).
pub const HOLDOUT_SUBJECTS: [u32; 3] = [11, 12, 13];

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// A training run's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub model: ModelConfig,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub optimizer: Optimizer,
    /// Background samples kept per training volume (None = all).
    pub background_cap: Option<usize>,
    /// Random gain augmentation: intensities × U(1 − g, 1 + g).
    pub gain_jitter: f64,
    /// Random crop-centre shift, ± pixels (rows and columns of the 150×150 image).
    pub shift_jitter: f64,
    /// Random zoom of the crops, × U(1 − z, 1 + z).
    pub zoom_jitter: f64,
    /// Adam weight decay.
    pub weight_decay: f64,
    pub seed: u64,
    /// Training subjects held out of training to validate on (empty = validate on new
    /// sessions of the training subjects). Unseen subjects are what the test set measures.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holdout_subjects: Vec<u32>,
    /// Validate on the benchmark's 8 held-out subjects that snapshots are chosen on
    /// (`Split::Select`, never trained or tested on), and train on all 14 training subjects.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub validate_on_select: bool,
    /// After training, choose the background logit offset ([`calibrate_background`]) on the
    /// validation set and store it with the model.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub calibrate_background: bool,
    /// Ship the epoch with the best validation macro F1 instead of the last one.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub keep_best: bool,
    /// With `keep_best`: stop after this many epochs without a better validation F1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patience: Option<usize>,
    /// Look-alike backgrounds per site and volume in the training data
    /// ([`crate::dataset::Protocol::hard_negatives`]; 0 = none, the paper).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub hard_negatives: usize,
    /// Further subjects trained on beside the benchmark's 14 (the first N of its `extra`
    /// split, one volume each; 0 = none, the paper). Beyond the paper.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub extra_subjects: usize,
}

impl TrainConfig {
    /// The paper's setting (DESIGN.md §7): VGG-16, SGD, batch 16, 50 epochs, lr 1e-4. A GPU job.
    pub fn paper(msf: bool) -> TrainConfig {
        TrainConfig {
            model: ModelConfig { arch: Arch::Vgg16, input: 150, msf, width: 0, grid: 1, background_logit: 0.0 },
            epochs: 50,
            batch: 16,
            lr: 1e-4,
            optimizer: Optimizer::Sgd,
            background_cap: Some(crate::dataset::BACKGROUND_CAP),
            gain_jitter: 0.0,
            shift_jitter: 0.0,
            zoom_jitter: 0.0,
            weight_decay: 0.0,
            seed: 0,
            holdout_subjects: vec![],
            validate_on_select: false,
            calibrate_background: false,
            keep_best: false,
            patience: None,
            hard_negatives: 0,
            extra_subjects: 0,
        }
    }

    /// The small backbone at 75 × 75 with Adam: trains on two CPU cores in minutes.
    pub fn cpu(msf: bool) -> TrainConfig {
        TrainConfig {
            model: ModelConfig { arch: Arch::Small, input: 75, msf, width: 16, grid: 4, background_logit: 0.0 },
            epochs: 16,
            batch: 32,
            lr: 1e-3,
            optimizer: Optimizer::Adam,
            background_cap: Some(crate::dataset::BACKGROUND_CAP),
            gain_jitter: 0.3,
            shift_jitter: 8.0,
            zoom_jitter: 0.1,
            weight_decay: 1e-4,
            seed: 0,
            // Validation on unseen subjects, and the best epoch kept: with new sessions of
            // the training subjects as validation, F1 there kept rising while the net learnt
            // the subjects (README of models/view_recognizer).
            holdout_subjects: HOLDOUT_SUBJECTS.to_vec(),
            validate_on_select: false,
            calibrate_background: false,
            keep_best: true,
            patience: Some(4),
            hard_negatives: 0,
            extra_subjects: 0,
        }
    }

    pub fn validate(&self) -> Result<(), crate::Error> {
        self.model.validate()?;
        if self.epochs == 0 || self.batch == 0 || self.patience == Some(0) {
            return Err(crate::Error::Config("epochs, batch and patience must be ≥ 1".into()));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(crate::Error::Config(format!("lr {} must be > 0", self.lr)));
        }
        if !(0.0..1.0).contains(&self.gain_jitter) || !(0.0..0.5).contains(&self.zoom_jitter) {
            return Err(crate::Error::Config(format!(
                "gain_jitter {} must be in [0, 1) and zoom_jitter {} in [0, 0.5)",
                self.gain_jitter, self.zoom_jitter
            )));
        }
        if !(0.0..=75.0).contains(&self.shift_jitter) || self.weight_decay.is_nan() || self.weight_decay < 0.0 {
            return Err(crate::Error::Config("shift_jitter must be 0…75 px and weight_decay ≥ 0".into()));
        }
        Ok(())
    }
}

/// MSF inputs and labels of `idx` as tensors (with optional gain jitter).
/// Augmentation ranges for [`batch`]: gain, shift (px), zoom.
#[derive(Debug, Clone, Copy)]
pub struct Jitter {
    pub gain: f64,
    pub shift: f64,
    pub zoom: f64,
}

pub fn batch(
    ds: &Dataset,
    idx: &[usize],
    model: &ModelConfig,
    jitter: Option<(&mut scan_model::Rng, Jitter)>,
    device: Device,
) -> (Tensor, Tensor) {
    let s = model.input;
    let n = 3 * s * s;
    let mut x = vec![0f32; idx.len() * n];
    let mut y = Vec::with_capacity(idx.len());
    let mut jitter = jitter;
    for (k, &i) in idx.iter().enumerate() {
        let dst = &mut x[k * n..(k + 1) * n];
        match jitter.as_mut() {
            None => msf::input(ds.image(i), ds.size, ds.size, s, model.msf, dst),
            Some((rng, j)) => {
                let shift = [rng.range(-j.shift, j.shift), rng.range(-j.shift, j.shift)];
                let zoom = rng.range(1.0 - j.zoom, 1.0 + j.zoom);
                msf::input_jittered(ds.image(i), ds.size, ds.size, s, model.msf, shift, zoom, dst);
                let f = rng.range(1.0 - j.gain, 1.0 + j.gain) as f32;
                dst.iter_mut().for_each(|v| *v = (*v * f).min(1.0));
            }
        }
        y.push(ds.labels[i] as i64);
    }
    let xs = Tensor::from_slice(&x).view([idx.len() as i64, 3, s as i64, s as i64]).to_device(device);
    (xs, Tensor::from_slice(&y).to_device(device))
}

/// Predicted classes of every sample (eval mode), batch by batch.
pub fn predict(net: &Net, ds: &Dataset, batch_size: usize) -> Vec<Class> {
    let device = net.vs.device();
    let mut out = Vec::with_capacity(ds.len());
    let all: Vec<usize> = (0..ds.len()).collect();
    for chunk in all.chunks(batch_size.max(1)) {
        let (xs, _) = batch(ds, chunk, &net.config, None, device);
        let p = net.probabilities(&xs).argmax(-1, false).to_device(Device::Cpu);
        let v = Vec::<i64>::try_from(p).expect("argmax is a 1-D int64 tensor");
        out.extend(v.into_iter().map(|k| Class::from_index(k as usize).expect("4 classes")));
    }
    out
}

pub fn confusion(net: &Net, ds: &Dataset) -> Confusion {
    let mut c = Confusion::default();
    for (t, p) in ds.labels.iter().zip(predict(net, ds, 64)) {
        c.add(*t, p);
    }
    c
}

/// One row of the training log.
#[derive(Debug, Clone, Serialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub loss: f64,
    pub accuracy: f64,
    pub val_macro_f1: f64,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Checkpoint {
    epoch: usize,
    config: TrainConfig,
    /// The best validation epoch so far (1-based) and its macro F1, for `keep_best`.
    #[serde(default)]
    best: Option<(usize, f64)>,
}

/// One pass over `train` in `order`: (summed loss, right predictions, images seen).
#[allow(clippy::too_many_arguments)]
fn one_epoch(
    net: &mut Net,
    opt: &mut nn::Optimizer,
    train: &Dataset,
    order: &[usize],
    cfg: &TrainConfig,
    class_w: &Tensor,
    rng: &mut scan_model::Rng,
    epoch: usize,
    progress: bool,
) -> Result<(f64, usize, usize), crate::Error> {
    let steps = train.len().div_ceil(cfg.batch);
    let device = class_w.device();
    let bar = if progress { indicatif::ProgressBar::new(steps as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} {msg} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("{}/{}", epoch + 1, cfg.epochs));
    let (mut loss_sum, mut right, mut seen) = (0.0, 0usize, 0usize);
    for chunk in order.chunks(cfg.batch) {
        let j = Jitter { gain: cfg.gain_jitter, shift: cfg.shift_jitter, zoom: cfg.zoom_jitter };
        let jitter = (j.gain > 0.0 || j.shift > 0.0 || j.zoom > 0.0).then_some((&mut *rng, j));
        let (xs, ys) = batch(train, chunk, &cfg.model, jitter, device);
        let logits = net.forward_t(&xs, true);
        let loss = logits.cross_entropy_loss(&ys, Some(class_w), tch::Reduction::Mean, -100, 0.0);
        opt.backward_step(&loss);
        let l = f64::try_from(&loss)?;
        if !l.is_finite() {
            return Err(crate::Error::Training(format!("the loss diverged (NaN/inf) at epoch {}", epoch + 1)));
        }
        loss_sum += l * chunk.len() as f64;
        right += i64::try_from(logits.argmax(-1, false).eq_tensor(&ys).sum(Kind::Int64))? as usize;
        seen += chunk.len();
        bar.inc(1);
        bar.set_message(format!("loss {:.4} acc {:.3}", loss_sum / seen as f64, right as f64 / seen as f64));
    }
    bar.finish_and_clear();
    Ok((loss_sum, right, seen))
}

/// Trains on `train`, validating on `val` after each epoch. Writes into `out`: `train.csv`,
/// `checkpoint.{safetensors,yaml}` + `checkpoint_state.yaml` each epoch (resumed from when
/// `resume`), every epoch's weights as `epochs/NN.{safetensors,yaml}`, with `keep_best`
/// the best validation epoch as `best.{safetensors,yaml}`, and the final
/// `model.{safetensors,yaml}`: the best epoch with `keep_best`, else the last. Adam's moments
/// are not checkpointed: a resumed run restarts them.
pub fn train(
    cfg: &TrainConfig,
    train: &Dataset,
    val: &Dataset,
    out: &Path,
    resume: bool,
    imagenet: Option<&Path>,
    progress: bool,
) -> Result<(Net, Vec<EpochLog>), crate::Error> {
    cfg.validate()?;
    if train.is_empty() {
        return Err(crate::Error::Training("the training set is empty".into()));
    }
    std::fs::create_dir_all(out).map_err(crate::Error::io(out))?;
    let device = Device::cuda_if_available();
    tch::manual_seed(cfg.seed as i64);
    let mut net = Net::new(cfg.model.clone(), device)?;
    let ckpt = out.join("checkpoint");
    let state_path = out.join("checkpoint_state.yaml");
    let mut first_epoch = 0;
    let mut best: Option<(usize, f64)> = None;
    let csv_path = out.join("train.csv");
    if resume && state_path.exists() {
        let text = std::fs::read_to_string(&state_path).map_err(crate::Error::io(&state_path))?;
        let st: Checkpoint = serde_yaml::from_str(&text).map_err(|e| crate::Error::file(&state_path)(e.to_string()))?;
        if st.config != *cfg {
            return Err(crate::Error::file(&state_path)(
                "the checkpoint was made with other settings; use a new --out or drop --resume".into(),
            ));
        }
        net.vs.load(ckpt.with_extension("safetensors")).map_err(|e| crate::Error::file(&ckpt)(e.to_string()))?;
        first_epoch = st.epoch + 1;
        best = st.best;
    } else {
        if let Some(p) = imagenet {
            let missing = net.load_imagenet(p)?;
            tracing::info!("ImageNet weights from {} ({missing} tensors not in the file)", p.display());
        }
        std::fs::write(&csv_path, "epoch,loss,accuracy,val_macro_f1,seconds\n").map_err(crate::Error::io(&csv_path))?;
    }
    let mut opt = match cfg.optimizer {
        Optimizer::Sgd => nn::Sgd { momentum: 0.9, ..Default::default() }.build(&net.vs, cfg.lr),
        Optimizer::Adam => nn::Adam { wd: cfg.weight_decay, ..Default::default() }.build(&net.vs, cfg.lr),
    }?;
    // Class weights: the classes are far from balanced.
    let counts = train.counts();
    // Square root of the inverse frequency: full inverse weights overcall the rare views.
    let weights: Vec<f32> =
        counts.iter().map(|&c| if c == 0 { 0.0 } else { (train.len() as f32 / (4.0 * c as f32)).sqrt() }).collect();
    let class_w = Tensor::from_slice(&weights).to_device(device);
    let mut rng = scan_model::Rng::new(cfg.seed ^ 0x7a11);
    let mut logs = vec![];
    for epoch in first_epoch..cfg.epochs {
        // Checked before each epoch, so a resumed run that had already stopped stays stopped.
        if let (true, Some(p), Some((b, _))) = (cfg.keep_best, cfg.patience, best)
            && epoch >= b + p
        {
            if progress {
                eprintln!("stopping: no better validation macro F1 for {p} epochs");
            }
            break;
        }
        let t0 = std::time::Instant::now();
        // Cosine decay to 10 % over the run (constant for the paper's SGD preset).
        if cfg.optimizer == Optimizer::Adam {
            let f = 0.55 + 0.45 * (std::f64::consts::PI * epoch as f64 / cfg.epochs as f64).cos();
            opt.set_lr(cfg.lr * f);
        }
        let mut order: Vec<usize> = (0..train.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let (loss_sum, right, seen) =
            one_epoch(&mut net, &mut opt, train, &order, cfg, &class_w, &mut rng, epoch, progress)?;
        let val_f1 = if val.is_empty() { f64::NAN } else { confusion(&net, val).macro_scores().f1 };
        let log = EpochLog {
            epoch: epoch + 1,
            loss: loss_sum / seen as f64,
            accuracy: right as f64 / seen as f64,
            val_macro_f1: val_f1,
            seconds: t0.elapsed().as_secs_f64(),
        };
        eprintln!(
            "epoch {}/{}: loss {:.4}  train acc {:.3}  val macro F1 {:.3}  ({:.0} s)",
            log.epoch, cfg.epochs, log.loss, log.accuracy, log.val_macro_f1, log.seconds
        );
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(&csv_path)
            .map_err(crate::Error::io(&csv_path))?;
        writeln!(f, "{},{:.6},{:.6},{:.6},{:.2}", log.epoch, log.loss, log.accuracy, log.val_macro_f1, log.seconds)
            .map_err(crate::Error::io(&csv_path))?;
        net.save(&ckpt)?;
        let epochs_dir = out.join("epochs");
        std::fs::create_dir_all(&epochs_dir).map_err(crate::Error::io(&epochs_dir))?;
        net.save(&epochs_dir.join(format!("{:02}", epoch + 1)))?;
        // NaN (no validation set) never counts: then the last epoch is kept.
        let f1 = log.val_macro_f1;
        if cfg.keep_best && !f1.is_nan() && best.is_none_or(|(_, f)| f1 > f) {
            best = Some((epoch + 1, f1));
            net.save(&out.join("best"))?;
        }
        let st = Checkpoint { epoch, config: cfg.clone(), best };
        std::fs::write(&state_path, serde_yaml::to_string(&st)?).map_err(crate::Error::io(&state_path))?;
        logs.push(log);
    }
    finish(&mut net, cfg, best, val, out, progress)?;
    Ok((net, logs))
}

/// The end of a run: the best epoch back (with `keep_best`), the background offset chosen
/// (with `calibrate_background`), and `model.{safetensors,yaml}` written.
fn finish(
    net: &mut Net,
    cfg: &TrainConfig,
    best: Option<(usize, f64)>,
    val: &Dataset,
    out: &Path,
    progress: bool,
) -> Result<(), crate::Error> {
    if let Some((e, f)) = best.filter(|_| cfg.keep_best) {
        let w = out.join("best.safetensors");
        net.vs.load(&w).map_err(|e| crate::Error::file(&w)(e.to_string()))?;
        if progress {
            eprintln!("kept epoch {e} of {} (best validation macro F1 {f:.3})", cfg.epochs);
        }
    }
    if cfg.calibrate_background && !val.is_empty() {
        let c = calibrate_background(net, val);
        net.config.background_logit = c.offset;
        if progress {
            eprintln!(
                "background logit offset {:+.2} (validation macro F1 {:.3} → {:.3})",
                c.offset, c.f1_before, c.f1_after
            );
        }
    }
    net.save(&out.join("model"))
}

/// What [`calibrate_background`] chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The net's new background logit offset (its old one plus the step chosen).
    pub offset: f64,
    pub f1_before: f64,
    pub f1_after: f64,
}

/// The background logit offset that maximises macro F1 on `val`, a held-out set: the class
/// weights of training trade precision for recall, and held-out subjects show where that
/// trade should sit. Steps of 0.25 from −4 to +8 added to the net's own offset; among equal
/// F1s the smallest step wins.
pub fn calibrate_background(net: &Net, val: &Dataset) -> Calibration {
    let device = net.vs.device();
    let all: Vec<usize> = (0..val.len()).collect();
    let mut logp: Vec<[f64; 4]> = Vec::with_capacity(val.len());
    for chunk in all.chunks(64) {
        let (xs, _) = batch(val, chunk, &net.config, None, device);
        let p = net.probabilities(&xs).clamp_min(1e-12).log().to_device(Device::Cpu).to_kind(tch::Kind::Double);
        let v = Vec::<f64>::try_from(p.view([-1])).expect("N × 4 log-probabilities");
        logp.extend(v.chunks(4).map(|r| [r[0], r[1], r[2], r[3]]));
    }
    let f1_at = |b: f64| {
        let mut c = Confusion::default();
        for (t, l) in val.labels.iter().zip(&logp) {
            let k = (0..4).max_by(|&i, &j| {
                let (a, z) = (l[i] + if i == 3 { b } else { 0.0 }, l[j] + if j == 3 { b } else { 0.0 });
                a.total_cmp(&z).then(j.cmp(&i))
            });
            c.add(*t, Class::from_index(k.expect("4 classes")).expect("4 classes"));
        }
        c.macro_scores().f1
    };
    let f1_before = f1_at(0.0);
    let (mut step, mut f1_after) = (0.0f64, f1_before);
    for k in -16..=32 {
        let b = k as f64 * 0.25;
        let f = f1_at(b);
        if f > f1_after || (f == f1_after && b.abs() < step.abs()) {
            (step, f1_after) = (b, f);
        }
    }
    Calibration { offset: net.config.background_logit + step, f1_before, f1_after }
}

/// The shipped weights that the node, `evaluate-recognizer`, the `+dl` methods and the
/// benchmarks use by default: trained on the v2 patients with look-alike hard negatives, and
/// without MSF, because on held-out subjects the no-MSF net is the better one here, unlike in
/// the paper (models/view_recognizer/README.md).
pub const DEFAULT_WEIGHTS: &str = "v2_cpu_nomsf";

/// Where the shipped weights live: `<workspace>/models/view_recognizer/<name>`.
pub fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/view_recognizer").join(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 4 classes of 32 × 32 images, each a bright bar at a class-specific place, with noise.
    fn bars(n_per_class: usize, seed: u64) -> Dataset {
        let mut rng = scan_model::Rng::new(seed);
        let mut ds = Dataset { size: 32, ..Default::default() };
        for k in 0..n_per_class * 4 {
            let c = Class::from_index(k % 4).expect("4 classes");
            let img: Vec<u8> = (0..32 * 32)
                .map(|i| {
                    let (r, col) = (i / 32, i % 32);
                    let on = match c {
                        Class::Psl => r < 8,
                        Class::Psap => r >= 24,
                        Class::Tsp => col < 8,
                        Class::Background => col >= 24,
                    };
                    ((if on { 180.0 } else { 40.0 }) + rng.range(-30.0, 30.0)) as u8
                })
                .collect();
            ds.push(&img, c, (k % 3) as u16);
        }
        ds
    }

    fn tiny(keep_best: bool) -> TrainConfig {
        TrainConfig {
            model: ModelConfig { arch: Arch::Small, input: 16, msf: false, width: 4, grid: 1, background_logit: 0.0 },
            epochs: 4,
            batch: 8,
            lr: 3e-3,
            keep_best,
            patience: None,
            hard_negatives: 0,
            ..TrainConfig::cpu(false)
        }
    }

    #[test]
    fn calibration_undoes_a_bias_against_background_and_is_stored_with_the_model() {
        tch::set_num_threads(1);
        let (train_set, val) = (bars(24, 1), bars(8, 2));
        let dir = std::env::temp_dir().join(format!("sononav_calibrate_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = TrainConfig { calibrate_background: true, epochs: 8, ..tiny(false) };
        let (mut net, _) = train(&cfg, &train_set, &val, &dir, false, None, false).expect("trains");
        // What training chose is what the saved model loads with, and it scores the same.
        let saved = Net::load(&dir.join("model"), Device::Cpu).expect("loads");
        assert_eq!(saved.config.background_logit, net.config.background_logit);
        let good = confusion(&net, &val).macro_scores().f1;
        assert!(good > 0.9, "the bars are easy: F1 {good}");
        // A net pushed hard against background calls backgrounds views; calibrating on
        // held-out data takes the push back out, and never makes F1 worse.
        let base = net.config.background_logit;
        net.config.background_logit = base - 4.0;
        let biased = confusion(&net, &val);
        assert!(biased.macro_scores().f1 < good - 0.05, "the push must hurt: {}", biased.macro_scores().f1);
        let c = calibrate_background(&net, &val);
        assert!(c.f1_after > c.f1_before && (c.f1_before - biased.macro_scores().f1).abs() < 1e-12, "{c:?}");
        assert!(c.offset > base - 4.0, "{c:?}");
        net.config.background_logit = c.offset;
        assert!((confusion(&net, &val).macro_scores().f1 - c.f1_after).abs() < 1e-12);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn keep_best_ships_the_best_validation_epoch_and_keep_last_the_last() {
        tch::set_num_threads(1);
        // Validation labels rotated by one class: the better the net learns the training set,
        // the worse it does there, so the best validation epoch is not the last.
        let (train_set, mut val) = (bars(8, 1), bars(4, 2));
        for l in val.labels.iter_mut() {
            *l = Class::from_index((*l as usize + 1) % 4).expect("4 classes");
        }
        for keep_best in [true, false] {
            let dir = std::env::temp_dir().join(format!("sononav_keep_best_{keep_best}_{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            let (net, logs) = train(&tiny(keep_best), &train_set, &val, &dir, false, None, false).expect("trains");
            assert_eq!(logs.len(), 4);
            // The first epoch with the highest F1 (later ties do not replace it).
            let best = logs.iter().fold(&logs[0], |b, l| if l.val_macro_f1 > b.val_macro_f1 { l } else { b });
            assert!(
                best.epoch < 4,
                "the setup must make an earlier epoch best: {:?}",
                logs.iter().map(|l| l.val_macro_f1).collect::<Vec<_>>()
            );
            let want = if keep_best { best.epoch } else { 4 };
            let model = std::fs::read(dir.join("model.safetensors")).expect("model written");
            let epoch = std::fs::read(dir.join(format!("epochs/{want:02}.safetensors"))).expect("epoch written");
            assert!(model == epoch, "model.safetensors is not epoch {want} (keep_best {keep_best})");
            let f1 = confusion(&net, &val).macro_scores().f1;
            assert!((f1 - logs[want - 1].val_macro_f1).abs() < 1e-9, "returned net: F1 {f1} vs the log's");
            assert_eq!(dir.join("best.safetensors").exists(), keep_best);
            std::fs::remove_dir_all(&dir).ok();
        }
    }

    #[test]
    fn patience_stops_once_the_best_epoch_is_that_many_epochs_old() {
        tch::set_num_threads(1);
        let (train_set, mut val) = (bars(8, 1), bars(4, 2));
        for l in val.labels.iter_mut() {
            *l = Class::from_index((*l as usize + 1) % 4).expect("4 classes");
        }
        let dir = std::env::temp_dir().join(format!("sononav_patience_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = TrainConfig { epochs: 10, patience: Some(2), ..tiny(true) };
        let (_, logs) = train(&cfg, &train_set, &val, &dir, false, None, false).expect("trains");
        let best = logs.iter().fold(&logs[0], |b, l| if l.val_macro_f1 > b.val_macro_f1 { l } else { b });
        assert_eq!(logs.len(), best.epoch + 2, "stopped 2 epochs after the best");
        assert!(logs.len() < 10);
        let model = std::fs::read(dir.join("model.safetensors")).expect("model");
        assert!(model == std::fs::read(dir.join(format!("epochs/{:02}.safetensors", best.epoch))).expect("best epoch"));
        // Resuming a run that stopped trains no further and keeps the same epoch.
        let (_, more) = train(&cfg, &train_set, &val, &dir, true, None, false).expect("resumes");
        assert!(more.is_empty(), "a stopped run trained {} more epochs on resume", more.len());
        assert!(model == std::fs::read(dir.join("model.safetensors")).expect("model"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn without_a_validation_set_keep_best_keeps_the_last_epoch() {
        tch::set_num_threads(1);
        let dir = std::env::temp_dir().join(format!("sononav_keep_best_noval_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = TrainConfig { epochs: 2, ..tiny(true) };
        let empty = Dataset { size: 32, ..Default::default() };
        train(&cfg, &bars(4, 3), &empty, &dir, false, None, false).expect("trains");
        let model = std::fs::read(dir.join("model.safetensors")).expect("model");
        assert!(model == std::fs::read(dir.join("epochs/02.safetensors")).expect("epoch 2"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn older_configs_without_holdout_fields_load_as_before() {
        let mut old = TrainConfig::paper(true);
        let text = serde_yaml::to_string(&old).expect("yaml");
        assert!(!text.contains("holdout") && !text.contains("keep_best"), "defaults are not written");
        let back: TrainConfig = serde_yaml::from_str(&text).expect("loads");
        assert_eq!(back, old);
        assert!(!text.contains("validate_on_select"));
        old.holdout_subjects = vec![11];
        old.keep_best = true;
        old.validate_on_select = true;
        let back: TrainConfig = serde_yaml::from_str(&serde_yaml::to_string(&old).expect("yaml")).expect("loads");
        assert_eq!(back, old);
    }
}

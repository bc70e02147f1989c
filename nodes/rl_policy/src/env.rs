//! The navigation environment of DESIGN.md §5, in process: a virtual patient, the probe
//! kinematics of sim_probe, the hierarchical step, the reward with and without the
//! acoustic-shadow term, the termination rules and the random episode start.
//!
//! Units: poses in metres (world_from_probe), angles in radians inside, steps and thresholds
//! in mm and degrees in [`EnvConfig`]. Observations are the last 4 images (mono8, `obs_size`
//! square, box-downsampled from the imaging model's 150×150 when smaller). [`VecNavEnv`]
//! steps several [`NavEnv`]s at once, their exact maps batched (same results, more steps/s).

use confidence_map::fast::FastConfidence;
use confidence_map::{ConfidenceSolver, Params as ConfParams, roi};
use scan_model::rng::mix;
use scan_model::{Action, HierarchicalStep, Outcome, Pose, ProbeKinematics, Rng, StdView, StepChange, StepConfig};
use serde::{Deserialize, Serialize};
use sim_probe::phantom::Phantom;
use sim_probe::{ImagingParams, Slicer};
use std::collections::VecDeque;

/// Frames in an observation.
pub const FRAMES: usize = 4;

/// The previous-action byte of an observation where there was none (an episode start).
pub const NO_ACTION: u8 = 255;

/// At most this many previous actions: one per move between the stacked frames.
pub const MAX_PREV_ACTIONS: usize = FRAMES - 1;

/// Splits an observation into its frames (`FRAMES × frame_len` bytes: `size × size`, plus
/// the heading byte with [`EnvConfig::heading`]) and the previous actions of its trailing
/// bytes, most recent first (None for [`NO_ACTION`]; empty where the observation has no such
/// bytes).
pub fn split_observation(obs: &[u8], frame_len: usize) -> (&[u8], Vec<Option<usize>>) {
    let n = FRAMES * frame_len;
    match obs.len().checked_sub(n) {
        Some(k) if k <= MAX_PREV_ACTIONS => {
            (&obs[..n], obs[n..].iter().map(|&b| (b < 10).then_some(b as usize)).collect())
        }
        _ => (obs, vec![]),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Use the acoustic-shadow reward term λ·Δc.
    pub asr: bool,
    /// ROI of the shadow term; None = the view's (0 for PSL, 1 for PSAP and TSP).
    pub roi: Option<usize>,
    /// The hierarchical step (the coordinator's too): written flat, as before.
    #[serde(flatten)]
    pub step: StepConfig,
    pub goal_mm: f64,
    pub goal_deg: f64,
    /// Out of the patient below this fraction of non-zero pixels.
    pub min_nonzero: f64,
    /// End the episode at the goal (training) or let the step rule end it (evaluation).
    pub stop_at_goal: bool,
    /// Observation image size (150 = the imaging model's; 75 = 2× box-downsampled).
    pub obs_size: usize,
    /// Confidence maps: 1 = exact; k > 1 = confidence_map's reduced-accuracy mode.
    pub confidence_downsample: usize,
    /// Append the previous action to the observation (one byte, [`NO_ACTION`] at an episode
    /// start) for a net made with `NetConfig::prev_action`; a departure from DESIGN.md §5.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub prev_action: bool,
    /// With `prev_action`: how many previous actions, one byte each, most recent first
    /// (1 … [`MAX_PREV_ACTIONS`]).
    #[serde(skip_serializing_if = "is_one")]
    pub prev_actions: usize,
    /// Each frame carries one more byte: the probe's heading when it was taken
    /// ([`heading_byte`], from the robot's kinematics), for a net made with
    /// `NetConfig::heading`; a departure from DESIGN.md §5 (models/rl_policy/README.md).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub heading: bool,
    /// Training only: each episode's observations are seen through a random [`Look`] (zoom,
    /// depth shift, gain, gamma), as if another subject's anatomy and another machine's
    /// settings; the reward still comes from the true image. A departure from DESIGN.md §5:
    /// on the v2 patients the policies fit their 14 training subjects and not unseen ones
    /// (models/rl_policy/README.md, "Training subjects against unseen ones").
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub augment: bool,
    /// Slice from the bricked layout ([`Slicer::bricked`]): 2 bytes per voxel instead of 4,
    /// about 0.12 GB less per full-size volume, at half the slicing speed (a small part of
    /// a training step) and images within one grey level of the default layout's. For runs
    /// on many subjects.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub compact: bool,
}

/// How one episode's observations look under `EnvConfig::augment`: the image zoomed by
/// `zoom` about the top centre (the transducer), shifted down by `shift_px` (150-pixel
/// grid), then each intensity v becomes 255·min(1, gain·v/255)^gamma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    pub zoom: f64,
    pub shift_px: f64,
    pub gain: f64,
    pub gamma: f64,
}

impl Look {
    pub const IDENTITY: Look = Look { zoom: 1.0, shift_px: 0.0, gain: 1.0, gamma: 1.0 };

    /// A random look: zoom 0.9–1.1 (the subjects' size factor spans 0.86–1.14), shift ±10
    /// pixels (±7 mm: the lamina depth spans 38–52 mm), gain 0.8–1.25, gamma 0.8–1.25.
    pub fn random(rng: &mut Rng) -> Look {
        let log_uniform = |rng: &mut Rng, hi: f64| (rng.range(-1.0, 1.0) * f64::ln(hi)).exp();
        Look {
            zoom: rng.range(0.9, 1.1),
            shift_px: rng.range(-10.0, 10.0),
            gain: log_uniform(rng, 1.25),
            gamma: log_uniform(rng, 1.25),
        }
    }

    /// `src` (side × side) as this look shows it: bilinear resampling, zeros outside.
    pub fn apply(&self, src: &[u8], side: usize) -> Vec<u8> {
        let lut: Vec<f32> =
            (0..256).map(|v| (255.0 * (self.gain * v as f64 / 255.0).min(1.0).powf(self.gamma)) as f32).collect();
        let cx = (side as f64 - 1.0) / 2.0;
        let at = |x: isize, y: isize| -> f32 {
            if x < 0 || y < 0 || x >= side as isize || y >= side as isize {
                0.0
            } else {
                lut[src[y as usize * side + x as usize] as usize]
            }
        };
        let mut out = vec![0u8; side * side];
        for (y, row) in out.chunks_exact_mut(side).enumerate() {
            let sy = (y as f64 - self.shift_px) / self.zoom;
            let (y0, fy) = (sy.floor() as isize, (sy - sy.floor()) as f32);
            for (x, o) in row.iter_mut().enumerate() {
                let sx = cx + (x as f64 - cx) / self.zoom;
                let (x0, fx) = (sx.floor() as isize, (sx - sx.floor()) as f32);
                let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
                let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
                *o = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }
}

pub(crate) fn is_one(k: &usize) -> bool {
    *k == 1
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            asr: true,
            roi: None,
            step: StepConfig::default(),
            goal_mm: 1.0,
            goal_deg: 1.0,
            min_nonzero: 0.3,
            stop_at_goal: true,
            obs_size: 150,
            confidence_downsample: 1,
            prev_action: false,
            prev_actions: 1,
            heading: false,
            augment: false,
            compact: false,
        }
    }
}

impl EnvConfig {
    /// Bytes of one stacked frame: the image, and the heading byte with `heading`.
    pub fn frame_len(&self) -> usize {
        self.obs_size * self.obs_size + self.heading as usize
    }

    pub fn validate(&self) -> Result<(), crate::Error> {
        if self.obs_size == 0 || 150 % self.obs_size != 0 {
            return Err(crate::Error::Config(format!("obs_size {} must divide 150", self.obs_size)));
        }
        if self.roi.is_some_and(|r| r >= roi::ROI_COUNT) {
            return Err(crate::Error::Config(format!("roi must be 0…{}", roi::ROI_COUNT - 1)));
        }
        self.step.validate().map_err(crate::Error::from)?;
        if self.confidence_downsample == 0 {
            return Err(crate::Error::Config("confidence_downsample ≥ 1".into()));
        }
        if !(1..=MAX_PREV_ACTIONS).contains(&self.prev_actions) {
            return Err(crate::Error::Config(format!("prev_actions must be 1…{MAX_PREV_ACTIONS}")));
        }
        Ok(())
    }
}

/// The probe's heading as one byte: the angle of its +x axis (the elevational normal)
/// about world +z, in 256ths of a turn (1.4°), 0 along world +x. The patient lies along the
/// bed, so in the robot's base frame this says roughly how far the probe is turned from the
/// spine, which the image alone leaves ambiguous (models/rl_policy/README.md, "The sign of the
/// turn"). `offset_rad` is the patient's heading in the base frame (0 in the simulation).
pub fn heading_byte(world_from_probe: &Pose, offset_rad: f64) -> u8 {
    let r = &world_from_probe.rotation.0;
    let psi = r[1][0].atan2(r[0][0]) - offset_rad;
    let turns = psi / std::f64::consts::TAU;
    ((turns - turns.floor()) * 256.0).round() as u32 as u8
}

/// A `size × size` box-filtered (rounded mean) copy of a square `src` image of `side` pixels
/// whose rows are `step` bytes apart; `side` must be a multiple of `size`.
pub fn box_downsample(src: &[u8], side: usize, step: usize, size: usize) -> Vec<u8> {
    let k = side / size;
    let mut out = vec![0u8; size * size];
    for r in 0..size {
        for c in 0..size {
            let mut sum = 0u32;
            for dr in 0..k {
                for dc in 0..k {
                    sum += src[(r * k + dr) * step + c * k + dc] as u32;
                }
            }
            out[r * size + c] = ((sum + (k * k / 2) as u32) / (k * k) as u32) as u8;
        }
    }
    out
}

/// A random start on a patient whose volume spans `bounds` (x, y in m): x ~ U(0.3, 0.7)·W,
/// y ~ U(0.2, 0.8)·L, on the skin, probe z down, rotated about it uniformly in [0, 360°).
pub fn random_start_in(kin: &ProbeKinematics, bounds: ([f64; 2], [f64; 2]), rng: &mut Rng) -> Pose {
    kin.random_upright(bounds, rng)
}

/// The view's ROI and the sign λ of its shadow term (+1 PSL/PSAP: more confidence is better;
/// −1 TSP: the spinous process's shadow should be in the ROI).
pub fn view_roi(view: StdView) -> (usize, f64) {
    match view {
        StdView::Psl => (0, 1.0),
        StdView::Psap => (1, 1.0),
        StdView::Tsp => (1, -1.0),
    }
}

/// r_nav: progress in distance and angle, each normalised by its step, clipped to [−1, 1].
pub fn nav_reward(d_prev: f64, d: f64, th_prev: f64, th: f64, d_step: f64, th_step: f64) -> f64 {
    ((d_prev - d) / d_step + (th_prev - th) / th_step).clamp(-1.0, 1.0)
}

pub use sim_probe::kinematics::Convergence;

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    Goal,
    StepLimit,
    StepZero,
    OutOfPatient,
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    pub reward: f64,
    pub end: Option<End>,
    pub tilt_limited: bool,
    /// Distance to the goal after the step (m, rad).
    pub d: f64,
    pub theta: f64,
    /// Current step sizes (m, rad) after the step's convergence check.
    pub d_step: f64,
    pub theta_step: f64,
    /// ROI mean confidence after the step (NaN without the shadow term).
    pub confidence: f64,
}

/// One virtual patient and the probe on it.
pub struct NavEnv {
    pub cfg: EnvConfig,
    pub view: StdView,
    pub goal: Pose,
    pub kin: ProbeKinematics,
    slicer: Slicer,
    imaging: ImagingParams,
    conf: Option<ConfidenceState>,
    conf_params: ConfParams,
    pose: Pose,
    frames: VecDeque<Vec<u8>>,
    image: Vec<u8>,
    /// Confidence-map buffer, reused every step.
    map: Vec<f64>,
    steps: usize,
    step: HierarchicalStep,
    c_prev: f64,
    /// The last actions taken, most recent first (for `EnvConfig::prev_action`).
    prevs: [Option<Action>; MAX_PREV_ACTIONS],
    /// x, y ranges of the volume (m).
    bounds: ([f64; 2], [f64; 2]),
    /// This episode's look (`EnvConfig::augment`; the identity otherwise).
    look: Look,
}

enum ConfidenceState {
    Exact(ConfidenceSolver),
    Fast(FastConfidence),
}

impl NavEnv {
    pub fn new(ph: &Phantom, view: StdView, cfg: EnvConfig) -> Result<NavEnv, crate::Error> {
        cfg.validate()?;
        let imaging = ImagingParams::default();
        let conf = if cfg.asr {
            Some(if cfg.confidence_downsample > 1 {
                ConfidenceState::Fast(
                    FastConfidence::new(150, 150, cfg.confidence_downsample).map_err(crate::Error::from)?,
                )
            } else {
                ConfidenceState::Exact(ConfidenceSolver::new(150, 150).map_err(crate::Error::from)?)
            })
        } else {
            None
        };
        let o = ph.volume.world_from_index([0.0; 3]);
        let e = ph.volume.world_from_index([0, 1, 2].map(|a| (ph.volume.dims[a] - 1) as f64));
        let bounds = ([o[0] / 1000.0, e[0] / 1000.0], [o[1] / 1000.0, e[1] / 1000.0]);
        let kin = ProbeKinematics::new(ph.skin.clone());
        let goal = ph.view(view);
        Ok(NavEnv {
            cfg,
            view,
            goal,
            kin,
            slicer: if cfg.compact { Slicer::new(&ph.volume).bricked() } else { Slicer::new(&ph.volume) },
            imaging,
            conf,
            conf_params: ConfParams::default(),
            pose: goal,
            frames: VecDeque::new(),
            image: vec![0; 150 * 150],
            map: vec![0.0; 150 * 150],
            steps: 0,
            step: HierarchicalStep::new(&cfg.step),
            c_prev: f64::NAN,
            prevs: [None; MAX_PREV_ACTIONS],
            bounds,
            look: Look::IDENTITY,
        })
    }

    pub fn pose(&self) -> Pose {
        self.pose
    }
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// The current 150×150 image.
    pub fn image(&self) -> &[u8] {
        &self.image
    }
    pub fn step_sizes(&self) -> (f64, f64) {
        self.step.sizes()
    }

    /// A random start (DESIGN.md §5): x ~ U(0.3, 0.7)·W, y ~ U(0.2, 0.8)·L, on the skin, probe
    /// z down, rotated about it uniformly in [0, 360°).
    pub fn random_start(&self, rng: &mut Rng) -> Pose {
        random_start_in(&self.kin, self.bounds, rng)
    }

    /// Starts an episode at `start`; returns the first observation.
    pub fn reset_at(&mut self, start: Pose) -> Vec<u8> {
        self.pose = self.kin.on_skin(&start);
        self.steps = 0;
        self.step.restart();
        self.step.note(&self.pose);
        self.prevs = [None; MAX_PREV_ACTIONS];
        if self.cfg.augment {
            // Drawn from the start pose, so the trainer's random streams stay as without it.
            let bits = self.pose.translation.iter().fold(0x10c4u64, |h, v| mix(h ^ v.to_bits()));
            self.look = Look::random(&mut Rng::new(bits));
        }
        self.render();
        self.c_prev = self.confidence();
        let f = self.obs_frame();
        self.frames = std::iter::repeat_n(f, FRAMES).collect();
        self.observation()
    }

    /// Records the action behind the next observation (the coordinator's robot moves by
    /// [`NavEnv::teleport`], which does not know it); None forgets the earlier ones too.
    pub fn set_prev_action(&mut self, a: Option<Action>) {
        match a {
            Some(a) => self.push_prev(a),
            None => self.prevs = [None; MAX_PREV_ACTIONS],
        }
    }

    fn push_prev(&mut self, a: Action) {
        self.prevs.rotate_right(1);
        self.prevs[0] = Some(a);
    }

    /// Puts the probe at `pose` (on the skin) without an RL step, as the coordinator's robot
    /// does; the new image joins the frame stack. Returns the observation.
    pub fn teleport(&mut self, pose: &Pose) -> Vec<u8> {
        self.pose = self.kin.on_skin(pose);
        self.render();
        if self.frames.len() == FRAMES {
            self.frames.pop_front();
        }
        self.frames.push_back(self.obs_frame());
        self.observation()
    }

    /// The probe upright on the skin at (x, y) with yaw `yaw` (m, rad) and its image there,
    /// leaving the episode as it was (the coordinator's level sweeps).
    pub fn image_at(&self, x: f64, y: f64, yaw: f64) -> (Pose, Vec<u8>) {
        let p = self.kin.upright(x, y, yaw);
        (p, self.slicer.slice(&p, &self.imaging))
    }

    /// The x, y extent of the volume (m): the patient area random starts are drawn from.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        self.bounds
    }

    pub fn reset(&mut self, rng: &mut Rng) -> Vec<u8> {
        let s = self.random_start(rng);
        self.reset_at(s)
    }

    fn render(&mut self) {
        self.slicer.slice_into(&self.pose, &self.imaging, &mut self.image);
    }

    /// ROI mean confidence of the current image (NaN without the shadow term).
    fn confidence(&mut self) -> f64 {
        let map = &mut self.map;
        let ok = match &mut self.conf {
            None => return f64::NAN,
            Some(ConfidenceState::Exact(s)) => s.compute_into(&self.image, &self.conf_params, map).is_ok(),
            Some(ConfidenceState::Fast(s)) => s.compute_into(&self.image, &self.conf_params, map).is_ok(),
        };
        if !ok {
            // A blank image (probe off the patient) has no map: no confidence.
            self.map.fill(0.0);
            return 0.0;
        }
        self.roi_confidence(&self.map)
    }

    /// The confidence map of the current image (150 × 150, row-major; zeros without ASR or
    /// off the patient).
    pub fn confidence_map(&self) -> &[f64] {
        &self.map
    }

    /// The current image at the observation size (box filter), and with `heading` the
    /// probe's heading byte after it.
    fn obs_frame(&self) -> Vec<u8> {
        let mut f = if self.cfg.augment {
            box_downsample(&self.look.apply(&self.image, 150), 150, 150, self.cfg.obs_size)
        } else {
            box_downsample(&self.image, 150, 150, self.cfg.obs_size)
        };
        if self.cfg.heading {
            f.push(heading_byte(&self.pose, 0.0));
        }
        f
    }

    /// The stacked observation, FRAMES × obs_size × obs_size, oldest first; with
    /// `prev_action`, then the `prev_actions` previous actions' indices, most recent first
    /// ([`NO_ACTION`] for those before the episode's start).
    pub fn observation(&self) -> Vec<u8> {
        let mut o: Vec<u8> = self.frames.iter().flatten().copied().collect();
        if self.cfg.prev_action {
            o.extend(self.prevs[..self.cfg.prev_actions].iter().map(|p| p.map_or(NO_ACTION, |a| a.index() as u8)));
        }
        o
    }

    /// The pose an action would lead to, and whether the tilt limit stops it.
    pub fn preview(&self, a: Action) -> (Pose, Outcome) {
        let (ds, ts) = self.step.si();
        self.kin.apply(&self.pose, a, ds, ts)
    }

    /// The supervised policy: the action whose move most reduces the distance to the goal
    /// (largest r_nav; tilt-limited actions count as no move).
    pub fn supervised_action(&self) -> Action {
        let (d0, t0) = self.pose.distance(&self.goal);
        let (ds, ts) = self.step.si();
        let mut best = (f64::NEG_INFINITY, Action::ALL[0]);
        for a in Action::ALL {
            let (p, o) = self.preview(a);
            let r = if o == Outcome::TiltLimited {
                -0.5
            } else {
                let (d, t) = p.distance(&self.goal);
                nav_reward(d0, d, t0, t, ds, ts)
            };
            if r > best.0 {
                best = (r, a);
            }
        }
        best.1
    }

    /// The training labels of `DqnConfig::turn_above_deg`: while the orientation error
    /// exceeds `deg`, always RZ+ (one fixed way round); otherwise [`NavEnv::supervised_action`].
    /// On the mirror-symmetric phantom the poses (u, ψ) and (−u, −ψ) give one image, and the
    /// supervised policy turns them opposite ways; a fixed turn gives both the same label,
    /// and both reach the view's orientation (models/rl_policy/README.md).
    pub fn supervised_action_turning(&self, deg: f64) -> Action {
        let (_, t) = self.pose.distance(&self.goal);
        if deg > 0.0 && t.to_degrees() > deg { Action::RotZPos } else { self.supervised_action() }
    }

    /// Writes the episode in progress (pose, step count and sizes, convergence history,
    /// last confidence, previous actions, frame stack and, with `augment`, the look) for a
    /// checkpoint.
    pub fn write_state(&self, w: &mut crate::ckpt::Writer) {
        for row in self.pose.rotation.0 {
            row.iter().for_each(|&v| w.f64(v));
        }
        self.pose.translation.iter().for_each(|&v| w.f64(v));
        w.usize(self.steps);
        let (mm, deg) = self.step.sizes();
        w.f64(mm);
        w.f64(deg);
        let h = self.step.history();
        w.usize(h.len());
        h.iter().flatten().for_each(|&v| w.f64(v));
        w.f64(self.c_prev);
        for p in self.prevs {
            w.u64(p.map_or(u64::MAX, |a| a.index() as u64));
        }
        w.usize(self.frames.len());
        self.frames.iter().for_each(|f| w.bytes(f));
        if self.cfg.augment {
            let Look { zoom, shift_px, gain, gamma } = self.look;
            [zoom, shift_px, gain, gamma].into_iter().for_each(|v| w.f64(v));
        }
    }

    /// Restores what [`NavEnv::write_state`] wrote; the image is rendered again from the pose
    /// (the slicer is deterministic), so the next step is the one the saved run would take.
    pub fn read_state(&mut self, r: &mut crate::ckpt::Reader) -> Result<(), crate::ckpt::CkptError> {
        use crate::ckpt::CkptError;
        let mut rot = [[0.0; 3]; 3];
        for row in &mut rot {
            for v in row.iter_mut() {
                *v = r.f64("env pose")?;
            }
        }
        let mut t = [0.0; 3];
        for v in &mut t {
            *v = r.f64("env pose")?;
        }
        let pose = Pose { rotation: sim_probe::geom::Mat3(rot), translation: t };
        let steps = r.usize("env steps")?;
        let (d_step_mm, th_step_deg) = (r.f64("env step size")?, r.f64("env step size")?);
        let n = r.count(56, "env convergence history")?;
        let mut h = Vec::with_capacity(n);
        for _ in 0..n {
            let mut v = [0.0; 7];
            for x in &mut v {
                *x = r.f64("env convergence history")?;
            }
            h.push(v);
        }
        let c_prev = r.f64("env confidence")?;
        let mut prevs = [None; MAX_PREV_ACTIONS];
        for p in &mut prevs {
            *p = match r.u64("env previous actions")? {
                u64::MAX => None,
                i => Some(Action::from_index(i as usize).ok_or(CkptError::Invalid("env previous actions"))?),
            };
        }
        let n = r.count(8, "env frames")?;
        // None where the environment was never reset: a run with many volumes checkpoints
        // before every volume has had an episode.
        if n != FRAMES && n != 0 {
            return Err(CkptError::Mismatch { what: "env frames", got: n as u64, want: FRAMES as u64 });
        }
        let len = self.cfg.frame_len();
        let frames = (0..n).map(|_| r.bytes_of(len, "env frame").map(<[u8]>::to_vec)).collect::<Result<_, _>>()?;
        let look = if self.cfg.augment {
            let mut v = [0.0; 4];
            for x in &mut v {
                *x = r.f64("env look")?;
            }
            let [zoom, shift_px, gain, gamma] = v;
            if !(v.iter().all(|x| x.is_finite()) && zoom > 0.0 && gain > 0.0 && gamma > 0.0) {
                return Err(CkptError::Invalid("env look"));
            }
            Look { zoom, shift_px, gain, gamma }
        } else {
            Look::IDENTITY
        };
        if !pose.translation.iter().chain(pose.rotation.0.iter().flatten()).all(|v| v.is_finite()) {
            return Err(CkptError::Invalid("env pose"));
        }
        self.pose = pose;
        self.look = look;
        self.steps = steps;
        self.step.restore(d_step_mm, th_step_deg, &h);
        self.c_prev = c_prev;
        self.prevs = prevs;
        self.frames = frames;
        self.render();
        Ok(())
    }

    /// Applies an action: reward, hierarchical step, termination.
    pub fn step(&mut self, a: Action) -> (Vec<u8>, StepInfo) {
        let pending = self.begin_step(a);
        // c_t of this image (the shadow term compares consecutive images, whatever the branch).
        let confidence = self.confidence();
        self.finish_step(pending, confidence)
    }

    /// The first half of [`NavEnv::step`]: moves the probe and renders the new image, whose
    /// confidence the caller then computes (as [`VecNavEnv`] does for several at once).
    fn begin_step(&mut self, a: Action) -> PendingStep {
        let (d0, t0) = self.pose.distance(&self.goal);
        let (ds, ts) = self.step.si();
        let (next, outcome) = self.preview(a);
        self.steps += 1;
        self.push_prev(a);
        self.pose = next;
        self.render();
        PendingStep { d0, t0, ds, ts, tilt_limited: outcome == Outcome::TiltLimited }
    }

    /// The ROI mean of `map` for this environment's view (or `cfg.roi`).
    fn roi_confidence(&self, map: &[f64]) -> f64 {
        let roi_idx = self.cfg.roi.unwrap_or(view_roi(self.view).0);
        roi::roi_mean(map, 150, 150, &roi::candidate_rois(150)[roi_idx])
    }

    /// The second half of [`NavEnv::step`], given the ROI mean confidence of the new image.
    fn finish_step(&mut self, pending: PendingStep, confidence: f64) -> (Vec<u8>, StepInfo) {
        let PendingStep { d0, t0, ds, ts, tilt_limited } = pending;
        let (d, t) = self.pose.distance(&self.goal);
        let nonzero = sim_probe::imaging::nonzero_fraction(&self.image);
        let c_prev = std::mem::replace(&mut self.c_prev, confidence);
        let mut end = None;
        let reward = if nonzero < self.cfg.min_nonzero {
            end = Some(End::OutOfPatient);
            -1.0
        } else if tilt_limited {
            -0.5
        } else if d * 1000.0 <= self.cfg.goal_mm && t.to_degrees() <= self.cfg.goal_deg {
            if self.cfg.stop_at_goal {
                end = Some(End::Goal);
            }
            10.0
        } else {
            let r = nav_reward(d0, d, t0, t, ds, ts);
            if self.cfg.asr { r + view_roi(self.view).1 * (confidence - c_prev) } else { r }
        };
        if self.step.reached(&self.pose) == StepChange::Zero && end.is_none() {
            end = Some(End::StepZero);
        }
        if end.is_none() && self.steps >= self.cfg.step.max_steps {
            end = Some(End::StepLimit);
        }
        self.frames.pop_front();
        self.frames.push_back(self.obs_frame());
        let info = StepInfo {
            reward,
            end,
            tilt_limited,
            d,
            theta: t,
            d_step: self.step.si().0,
            theta_step: self.step.si().1,
            confidence,
        };
        (self.observation(), info)
    }
}

/// A step between [`NavEnv::begin_step`] and [`NavEnv::finish_step`]: the distances and
/// step sizes before the move.
struct PendingStep {
    d0: f64,
    t0: f64,
    ds: f64,
    ts: f64,
    tilt_limited: bool,
}

/// Steps several [`NavEnv`]s at once, computing their exact confidence maps in batches of
/// [`BatchStepper::lanes`] (4 with AVX2) with [`confidence_map::batch::BatchSolver`]. Each
/// step gives what the environment's own [`NavEnv::step`] would (maps within 1e-11); an
/// environment without the exact shadow reward (no ASR, or the ×2 map) simply steps alone.
pub struct BatchStepper {
    solver: confidence_map::batch::BatchSolver,
}

impl BatchStepper {
    pub fn new() -> Result<BatchStepper, crate::Error> {
        let solver = confidence_map::batch::BatchSolver::new(150, 150).map_err(crate::Error::from)?;
        Ok(BatchStepper { solver })
    }

    /// Maps per batch on this CPU: a count of environments that is a multiple of it wastes
    /// no lanes.
    pub fn lanes(&self) -> usize {
        self.solver.lanes()
    }

    /// How the maps are batched on this CPU, in words.
    pub fn kernel_name(&self) -> &'static str {
        self.solver.kernel_name()
    }

    /// One action per environment; returns each one's observation and step information.
    pub fn step(&mut self, envs: &mut [&mut NavEnv], actions: &[Action]) -> Vec<(Vec<u8>, StepInfo)> {
        assert_eq!(actions.len(), envs.len(), "one action per environment");
        let lanes = self.solver.lanes();
        let mut out = Vec::with_capacity(envs.len());
        for (chunk, acts) in envs.chunks_mut(lanes).zip(actions.chunks(lanes)) {
            let exact = |e: &NavEnv| e.cfg.asr && e.cfg.confidence_downsample == 1;
            let params = chunk[0].conf_params;
            if chunk.len() == 1 || !chunk.iter().all(|e| exact(e) && e.conf_params == params) {
                out.extend(chunk.iter_mut().zip(acts).map(|(e, &a)| e.step(a)));
                continue;
            }
            let pending: Vec<PendingStep> = chunk.iter_mut().zip(acts).map(|(e, &a)| e.begin_step(a)).collect();
            let (images, mut maps): (Vec<&[u8]>, Vec<&mut [f64]>) =
                chunk.iter_mut().map(|e| (&e.image[..], &mut e.map[..])).unzip();
            let res = self.solver.compute_into(&images, &params, &mut maps);
            for ((e, p), r) in chunk.iter_mut().zip(pending).zip(res) {
                let c = if r.is_ok() {
                    e.roi_confidence(&e.map)
                } else {
                    e.map.fill(0.0); // as NavEnv::confidence: a blank image has no map
                    0.0
                };
                out.push(e.finish_step(p, c));
            }
        }
        out
    }
}

/// Several environments on one patient stepped in lockstep by a [`BatchStepper`]. Each
/// environment is a [`NavEnv`] of its own (its own episode, pose and frames).
pub struct VecNavEnv {
    envs: Vec<NavEnv>,
    stepper: BatchStepper,
}

impl VecNavEnv {
    /// `count` environments on one patient; `cfg` must use the shadow reward with the exact
    /// map (otherwise there is nothing to batch: step the [`NavEnv`]s directly).
    pub fn new(ph: &Phantom, view: StdView, cfg: EnvConfig, count: usize) -> Result<VecNavEnv, crate::Error> {
        if !cfg.asr || cfg.confidence_downsample != 1 || count == 0 {
            return Err(crate::Error::Config(
                "VecNavEnv batches exact confidence maps: asr on, confidence_downsample 1, count ≥ 1".into(),
            ));
        }
        let stepper = BatchStepper::new()?;
        let envs = (0..count).map(|_| NavEnv::new(ph, view, cfg)).collect::<Result<Vec<_>, _>>()?;
        Ok(VecNavEnv { envs, stepper })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Maps per batch ([`BatchStepper::lanes`]).
    pub fn batch_size(&self) -> usize {
        self.stepper.lanes()
    }

    /// How the maps are batched on this CPU, in words.
    pub fn kernel_name(&self) -> &'static str {
        self.stepper.kernel_name()
    }

    pub fn env(&self, i: usize) -> &NavEnv {
        &self.envs[i]
    }

    /// Starts a new episode in environment `i` (one map, by its own solver).
    pub fn reset(&mut self, i: usize, rng: &mut Rng) -> Vec<u8> {
        self.envs[i].reset(rng)
    }

    /// Starts environment `i` at `start`.
    pub fn reset_at(&mut self, i: usize, start: Pose) -> Vec<u8> {
        self.envs[i].reset_at(start)
    }

    /// One action per environment; returns each one's observation and step information.
    pub fn step(&mut self, actions: &[Action]) -> Vec<(Vec<u8>, StepInfo)> {
        let mut envs: Vec<&mut NavEnv> = self.envs.iter_mut().collect();
        self.stepper.step(&mut envs, actions)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_step_config_reads_and_writes_flat_and_unknown_keys_are_refused() {
        use super::*;
        let text = "asr: false\nmax_steps: 7\nstart_step_mm: 4.0\nclose_pairs: 2\nobs_size: 75\n";
        let c: EnvConfig = serde_yaml::from_str(text).unwrap();
        assert_eq!((c.asr, c.step.max_steps, c.step.start_step_mm, c.step.close_pairs), (false, 7, 4.0, 2));
        assert_eq!(c.step.history, 30, "unset keys keep the paper's values");
        let back = serde_yaml::to_string(&c).unwrap();
        assert!(back.contains("\nmax_steps: 7\n") && !back.contains("step:"), "{back}");
        assert_eq!(serde_yaml::from_str::<EnvConfig>(&back).unwrap(), c);
        let e = serde_yaml::from_str::<EnvConfig>("max_step: 7\n").unwrap_err().to_string();
        assert!(e.contains("max_step"), "{e}");
    }

    use super::*;
    use sim_probe::geom::Mat3;
    use sim_probe::{PhantomSize, PhantomSpec};
    use std::sync::OnceLock;

    fn phantom() -> &'static Phantom {
        static P: OnceLock<Phantom> = OnceLock::new();
        P.get_or_init(|| Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap())
    }

    fn upright(x_mm: f64, y_mm: f64, deg: f64) -> Pose {
        let r = Mat3::from_axis_angle([0.0, 0.0, 1.0], deg.to_radians());
        let down = Mat3::from_columns([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
        Pose::new(r.mul(&down), [x_mm / 1000.0, y_mm / 1000.0, 0.0])
    }

    #[test]
    fn vec_env_steps_as_its_environments_would_alone() {
        // 9 environments: two full batches of 4 and a batch of 1. The truth is the same starts
        // and actions on plain NavEnvs, each map by the one-image solver.
        let cfg = EnvConfig { asr: true, ..Default::default() };
        let n = 9;
        let mut v = VecNavEnv::new(phantom(), StdView::Psl, cfg, n).unwrap();
        let mut solo: Vec<NavEnv> = (0..n).map(|_| NavEnv::new(phantom(), StdView::Psl, cfg).unwrap()).collect();
        let mut rng = Rng::new(7);
        for (i, e) in solo.iter_mut().enumerate() {
            let start = e.random_start(&mut rng);
            assert_eq!(v.reset_at(i, start), e.reset_at(start));
        }
        let mut ends = 0;
        for _ in 0..25 {
            let acts: Vec<Action> = (0..n).map(|_| Action::ALL[(rng.next_u64() % 10) as usize]).collect();
            let got = v.step(&acts);
            for (i, (e, &a)) in solo.iter_mut().zip(&acts).enumerate() {
                let (obs, info) = e.step(a);
                let (vobs, vinfo) = &got[i];
                assert_eq!(&obs, vobs);
                assert_eq!(
                    (info.end, info.tilt_limited, info.d, info.theta),
                    (vinfo.end, vinfo.tilt_limited, vinfo.d, vinfo.theta)
                );
                assert!(
                    (info.confidence - vinfo.confidence).abs() < 1e-9,
                    "{} vs {}",
                    info.confidence,
                    vinfo.confidence
                );
                assert!((info.reward - vinfo.reward).abs() < 1e-9, "{} vs {}", info.reward, vinfo.reward);
                let md = e
                    .confidence_map()
                    .iter()
                    .zip(v.env(i).confidence_map())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(md < 1e-9, "map differs by {md}");
                if info.end.is_some() {
                    ends += 1;
                    let start = e.random_start(&mut rng);
                    assert_eq!(v.reset_at(i, start), e.reset_at(start));
                }
            }
        }
        eprintln!("{ends} episodes ended and restarted");
        assert!(VecNavEnv::new(phantom(), StdView::Psl, EnvConfig { asr: false, ..cfg }, 2).is_err());
        assert!(VecNavEnv::new(phantom(), StdView::Psl, cfg, 0).is_err());
    }

    #[test]
    fn nav_reward_is_progress_over_the_step_clipped_to_one() {
        let (ds, ts) = (0.005, 5f64.to_radians());
        // A full step straight at the goal: +1; straight away: −1.
        assert!((nav_reward(0.020, 0.015, 0.1, 0.1, ds, ts) - 1.0).abs() < 1e-12);
        assert!((nav_reward(0.015, 0.020, 0.1, 0.1, ds, ts) + 1.0).abs() < 1e-12);
        // Half a step closer and 1° worse: 0.5 − 0.2 = 0.3.
        let r = nav_reward(0.020, 0.0175, 0.1, 0.1 + 1f64.to_radians(), ds, ts);
        assert!((r - 0.3).abs() < 1e-12, "{r}");
        // Both full steps better would be 2: clipped.
        assert_eq!(nav_reward(0.02, 0.015, 0.2, 0.2 - ts, ds, ts), 1.0);
        assert_eq!(nav_reward(0.015, 0.02, 0.2 - ts, 0.2, ds, ts), -1.0);
    }

    #[test]
    fn convergence_needs_three_close_pairs_among_the_last_30() {
        let mut c = Convergence::new(30, 3, 0.01);
        let (a, b) = (upright(400.0, 0.0, 0.0), upright(405.0, 0.0, 0.0));
        // A → B → A → B: pairs (A,A) and (B,B) = 2, not yet; the next A makes (A,A)×3 = 4.
        assert!(!c.push(&a));
        assert!(!c.push(&b));
        assert!(!c.push(&a));
        assert!(!c.push(&b));
        assert!(c.push(&a));
        // A walk that never returns does not converge, however long.
        let mut c = Convergence::new(30, 3, 0.01);
        assert!((0..100).all(|k| !c.push(&upright(400.0 + k as f64, 0.0, 0.0))));
        // Only the last 30 count: two old revisits pushed out of the window.
        let mut c = Convergence::new(30, 3, 0.01);
        c.push(&a);
        c.push(&a);
        c.push(&a); // 3 pairs already → converged at this push
        let mut c = Convergence::new(3, 3, 0.01);
        c.push(&a);
        c.push(&a);
        assert!(!c.push(&b), "window of 3: only one close pair");
        // 0.01 mm apart is the same pose; 0.02 mm is not.
        let mut c = Convergence::new(30, 1, 0.01);
        c.push(&upright(400.0, 0.0, 0.0));
        assert!(!c.push(&upright(400.02, 0.0, 0.0)));
        assert!(c.push(&upright(400.005, 0.0, 0.0)));
    }

    fn env(asr: bool, view: StdView) -> NavEnv {
        NavEnv::new(phantom(), view, EnvConfig { asr, ..Default::default() }).unwrap()
    }

    /// A run checkpoints every volume's environment, also those no episode has used yet
    /// (49 volumes, a stop at update 1 000): such an environment has no frames, reads back
    /// as it was, and still steps like a fresh one once reset. Other frame counts are errors.
    #[test]
    fn an_environment_never_reset_goes_through_a_checkpoint() {
        let ph = Phantom::generate(&PhantomSpec { size: PhantomSize::Small, ..Default::default() }).unwrap();
        let cfg = EnvConfig { asr: false, obs_size: 30, ..Default::default() };
        let fresh = NavEnv::new(&ph, StdView::Psl, cfg).unwrap();
        let mut w = crate::ckpt::Writer::new();
        fresh.write_state(&mut w);
        let mut back = NavEnv::new(&ph, StdView::Psl, cfg).unwrap();
        back.read_state(&mut crate::ckpt::Reader::new(&w.buf).unwrap()).unwrap();
        let (mut a, mut b) = (NavEnv::new(&ph, StdView::Psl, cfg).unwrap(), back);
        let start = a.random_start(&mut Rng::new(3));
        assert_eq!(a.reset_at(start), b.reset_at(start));
        for act in [Action::TransXPos, Action::RotZNeg, Action::TransYNeg] {
            assert_eq!(a.step(act).0, b.step(act).0);
        }
        // Two frames of the four: a damaged checkpoint.
        let mut env = NavEnv::new(&ph, StdView::Psl, cfg).unwrap();
        env.reset_at(start);
        env.frames.truncate(2);
        let mut w = crate::ckpt::Writer::new();
        env.write_state(&mut w);
        let mut other = NavEnv::new(&ph, StdView::Psl, cfg).unwrap();
        assert!(other.read_state(&mut crate::ckpt::Reader::new(&w.buf).unwrap()).is_err());
    }

    #[test]
    fn each_reward_branch_and_termination() {
        let mut e = env(false, StdView::Psl);
        let goal = e.goal;
        // Goal: one step of 5 mm from 5 mm away along the probe's +x (action index 0 = +x).
        let a = Action::ALL[0];
        let start = goal.compose(&a.transform(-0.005, 0.0));
        e.reset_at(start);
        let (_, i) = e.step(a);
        assert!(i.d * 1000.0 <= 1.0, "{}", i.d * 1000.0);
        assert_eq!((i.reward, i.end), (10.0, Some(End::Goal)));
        // r_nav: from 15 mm away, one step towards the goal gives exactly +1 (pure translation).
        let start = goal.compose(&a.transform(-0.015, 0.0));
        e.reset_at(start);
        let (_, i) = e.step(a);
        assert!((i.reward - 1.0).abs() < 0.05, "{}", i.reward);
        assert_eq!(i.end, None);
        // Tilt limit: a probe tilted by 28° that rotates 5° further stays put and gets −0.5.
        let rx = Action::RotXPos;
        let tilted = goal.compose(&rx.transform(0.0, 28f64.to_radians()));
        e.reset_at(tilted);
        let before = e.pose();
        let (_, i) = e.step(rx);
        assert!(i.tilt_limited && i.reward == -0.5 && e.pose() == before, "{i:?}");
        // Out of the patient: at the volume's far corner most of the image is outside it.
        let (bx, by) = e.bounds;
        let edge = e.kin.upright(bx[1], by[1], 45f64.to_radians());
        e.reset_at(edge);
        let (_, i) = e.step(Action::ALL[0]);
        assert_eq!(
            (i.reward, i.end),
            (-1.0, Some(End::OutOfPatient)),
            "nonzero {}",
            sim_probe::imaging::nonzero_fraction(e.image())
        );
        // Step limit: 120 steps without other ends.
        let mut e = NavEnv::new(
            phantom(),
            StdView::Psl,
            EnvConfig {
                asr: false,
                step: StepConfig { max_steps: 3, history: 2, ..Default::default() },
                ..Default::default()
            },
        )
        .unwrap();
        e.reset_at(goal.compose(&a.transform(-0.04, 0.0)));
        let ends: Vec<_> = (0..3).map(|_| e.step(a).1.end).collect();
        assert_eq!(ends, [None, None, Some(End::StepLimit)]);
    }

    #[test]
    fn oscillation_shrinks_the_step_to_zero_and_ends_the_episode() {
        let mut e = NavEnv::new(phantom(), StdView::Tsp, EnvConfig { asr: false, ..Default::default() }).unwrap();
        let (plus, minus) = (Action::ALL[0], Action::ALL[1]);
        e.reset_at(e.goal.compose(&plus.transform(-0.03, 0.0)));
        let mut sizes = vec![];
        let mut end = None;
        for k in 0..200 {
            let (_, i) = e.step(if k % 2 == 0 { plus } else { minus });
            sizes.push((i.d_step * 1000.0).round() as i64);
            if i.end.is_some() {
                end = i.end;
                break;
            }
        }
        assert_eq!(end, Some(End::StepZero));
        sizes.dedup();
        assert_eq!(sizes, [5, 4, 3, 2, 1, 0], "the step shrinks by 1 mm each time it converges");
    }

    #[test]
    fn shadow_term_adds_lambda_times_the_confidence_change() {
        let mut with = env(true, StdView::Tsp);
        let mut without = env(false, StdView::Tsp);
        let a = Action::ALL[2];
        let start = with.goal.compose(&Action::ALL[0].transform(-0.012, 0.0));
        with.reset_at(start);
        without.reset_at(start);
        let c0 = with.c_prev;
        let (_, i) = with.step(a);
        let (_, j) = without.step(a);
        assert!(c0.is_finite() && i.confidence.is_finite());
        // TSP: λ = −1.
        let want = j.reward - (i.confidence - c0);
        assert!((i.reward - want).abs() < 1e-9, "{} vs {}", i.reward, want);
        assert_eq!(view_roi(StdView::Psl), (0, 1.0));
        assert_eq!(view_roi(StdView::Psap), (1, 1.0));
    }

    #[test]
    fn the_supervised_policy_walks_to_the_goal() {
        let mut e = env(false, StdView::Psap);
        let mut rng = Rng::new(3);
        let mut finals = vec![];
        for _ in 0..5 {
            e.reset(&mut rng);
            let mut last = None;
            for _ in 0..120 {
                let (_, i) = e.step(e.supervised_action());
                last = Some(i);
                if i.end.is_some() {
                    break;
                }
            }
            finals.push(last.unwrap());
        }
        for f in &finals {
            assert!(f.end == Some(End::Goal) || f.d < 0.005, "{f:?}");
        }
    }

    #[test]
    fn the_previous_action_byte_follows_steps_and_resets() {
        let cfg = EnvConfig { asr: false, obs_size: 30, prev_action: true, ..Default::default() };
        let mut e = NavEnv::new(phantom(), StdView::Psl, cfg).unwrap();
        let n = FRAMES * 30 * 30;
        let g = e.goal;
        let o = e.reset_at(g);
        assert_eq!(o.len(), n + 1);
        assert_eq!(split_observation(&o, 900), (&o[..n], vec![None]));
        let (o, _) = e.step(Action::ALL[7]);
        assert_eq!(split_observation(&o, 900).1, vec![Some(7)]);
        e.set_prev_action(Some(Action::ALL[2]));
        let o = e.teleport(&e.pose());
        assert_eq!(o[n], 2);
        assert_eq!(e.reset_at(g)[n], NO_ACTION);
        // Without the option: the frames alone, which split into themselves.
        let mut plain = NavEnv::new(phantom(), StdView::Psl, EnvConfig { prev_action: false, ..cfg }).unwrap();
        let o = plain.reset_at(g);
        assert_eq!(o.len(), n);
        assert_eq!(split_observation(&o, 900), (&o[..], vec![]));
    }

    #[test]
    fn a_look_zooms_about_the_transducer_shifts_and_maps_intensities_in_closed_form() {
        let side = 9;
        let src: Vec<u8> = (0..side * side).map(|i| (i * 3 % 256) as u8).collect();
        assert_eq!(Look::IDENTITY.apply(&src, side), src);
        // A shift of 2 rows: row y shows row y − 2, and the top two rows are outside (0).
        let down = Look { shift_px: 2.0, ..Look::IDENTITY }.apply(&src, side);
        assert!(down[..2 * side].iter().all(|&v| v == 0));
        assert_eq!(&down[2 * side..], &src[..(side - 2) * side]);
        // Zoom 2 about the top centre: (x, y) shows (4 + (x − 4)/2, y/2); even offsets are pixels.
        let z = Look { zoom: 2.0, ..Look::IDENTITY }.apply(&src, side);
        for (x, y) in [(4, 0), (6, 2), (2, 4), (8, 8), (0, 6)] {
            let sx = (4 + (x as isize - 4) / 2) as usize;
            assert_eq!(z[y * side + x], src[(y / 2) * side + sx], "({x}, {y})");
        }
        // Gain and gamma: 255·min(1, g·v/255)^γ.
        let flat = vec![100u8; side * side];
        let l = Look { gain: 1.2, gamma: 0.8, ..Look::IDENTITY };
        let want = (255.0 * (1.2f64 * 100.0 / 255.0).powf(0.8)).round() as u8;
        assert!(l.apply(&flat, side).iter().all(|&v| v == want));
        assert!(Look { gain: 3.0, ..Look::IDENTITY }.apply(&flat, side).iter().all(|&v| v == 255));
        // Random looks stay in their ranges and differ.
        let mut r = Rng::new(3);
        let looks: Vec<Look> = (0..200).map(|_| Look::random(&mut r)).collect();
        for l in &looks {
            assert!((0.9..=1.1).contains(&l.zoom) && l.shift_px.abs() <= 10.0, "{l:?}");
            assert!((0.8..=1.25).contains(&l.gain) && (0.8..=1.25).contains(&l.gamma), "{l:?}");
        }
        assert!(looks.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn an_augmented_episode_sees_another_look_and_earns_the_same_rewards() {
        let cfg = EnvConfig { asr: true, obs_size: 30, confidence_downsample: 2, ..Default::default() };
        let mut plain = NavEnv::new(phantom(), StdView::Psl, cfg).unwrap();
        let mut aug = NavEnv::new(phantom(), StdView::Psl, EnvConfig { augment: true, ..cfg }).unwrap();
        let mut rng = Rng::new(11);
        let mut seen = vec![];
        for _ in 0..4 {
            let start = plain.random_start(&mut rng);
            let (o1, o2) = (plain.reset_at(start), aug.reset_at(start));
            assert_eq!(o1.len(), o2.len());
            assert_ne!(o1, o2, "the look changes the observation");
            // The same start gives the same look again (drawn from the pose).
            let look = aug.look;
            aug.reset_at(start);
            assert_eq!(aug.look, look);
            seen.push(look);
            for a in [Action::TransXPos, Action::RotZNeg, Action::TransYNeg] {
                let ((_, i1), (_, i2)) = (plain.step(a), aug.step(a));
                assert_eq!(i1, i2, "the reward comes from the true image");
            }
        }
        assert!(seen.windows(2).all(|w| w[0] != w[1]), "each start its own look: {seen:?}");
        // Off, the look is the identity (evaluation and the node never augment).
        assert_eq!(plain.look, Look::IDENTITY);
    }

    #[test]
    fn a_compact_env_walks_the_same_poses_and_sees_within_a_grey_level() {
        let cfg = EnvConfig { asr: false, obs_size: 30, ..Default::default() };
        let mut plain = NavEnv::new(phantom(), StdView::Psl, cfg).unwrap();
        let mut compact = NavEnv::new(phantom(), StdView::Psl, EnvConfig { compact: true, ..cfg }).unwrap();
        assert!(matches!(compact.slicer.path(), sim_probe::imaging::Path::Avx2 | sim_probe::imaging::Path::Scalar));
        let mut rng = Rng::new(5);
        for _ in 0..3 {
            let start = plain.random_start(&mut rng);
            let mut pair = (plain.reset_at(start), compact.reset_at(start));
            for a in [Action::TransXPos, Action::RotZNeg, Action::TransYNeg, Action::TransXNeg] {
                assert_eq!(pair.0.len(), pair.1.len());
                let most = pair.0.iter().zip(&pair.1).map(|(x, y)| (*x as i32 - *y as i32).abs()).max();
                assert!(most <= Some(1), "observations differ by {most:?} grey levels");
                let ((o1, _), (o2, _)) = (plain.step(a), compact.step(a));
                assert_eq!(plain.pose(), compact.pose(), "the kinematics do not see the layout");
                pair = (o1, o2);
            }
        }
    }

    #[test]
    fn each_frame_carries_the_heading_it_was_taken_at() {
        // The byte against the closed form: a turn of ψ about world z is round(ψ/2π·256).
        let up = |deg: f64| {
            let (s, c) = deg.to_radians().sin_cos();
            Pose {
                rotation: sim_probe::geom::Mat3([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                translation: [0.0; 3],
            }
        };
        for (deg, b) in [(0.0, 0u8), (90.0, 64), (180.0, 128), (-90.0, 192), (359.0, 255), (-0.5, 0), (45.0, 32)] {
            assert_eq!(heading_byte(&up(deg), 0.0), b, "{deg}°");
        }
        assert_eq!(heading_byte(&up(100.0), 10f64.to_radians()), 64, "the patient's heading is taken off");
        let cfg = EnvConfig { asr: false, obs_size: 30, heading: true, ..Default::default() };
        assert_eq!(cfg.frame_len(), 901);
        let mut e = NavEnv::new(phantom(), StdView::Psl, cfg).unwrap();
        let o = e.reset_at(e.goal);
        assert_eq!(o.len(), FRAMES * 901);
        let h0 = heading_byte(&e.pose(), 0.0);
        assert!((0..FRAMES).all(|i| o[i * 901 + 900] == h0));
        // Two turns of 5° each: the newest frames say so, the oldest still say where it was.
        e.step(Action::RotZPos);
        let (o, _) = e.step(Action::RotZPos);
        let h2 = heading_byte(&e.pose(), 0.0);
        assert_eq!(o[3 * 901 + 900], h2);
        assert_eq!(o[900], h0);
        let d = (h2 as i32 - h0 as i32).rem_euclid(256).min((h0 as i32 - h2 as i32).rem_euclid(256));
        assert!((6..=8).contains(&d), "10° is about 7/256 of a turn, got {d}");
        // The image bytes are the plain environment's.
        let mut plain = NavEnv::new(phantom(), StdView::Psl, EnvConfig { heading: false, ..cfg }).unwrap();
        let p = plain.reset_at(e.goal);
        let o = e.reset_at(e.goal);
        assert_eq!(&o[..900], &p[..900]);
    }

    #[test]
    fn three_previous_actions_are_the_last_three_most_recent_first() {
        let cfg = EnvConfig { asr: false, obs_size: 30, prev_action: true, prev_actions: 3, ..Default::default() };
        let mut e = NavEnv::new(phantom(), StdView::Psl, cfg).unwrap();
        let n = FRAMES * 30 * 30;
        let g = e.goal;
        assert_eq!(split_observation(&e.reset_at(g), 900).1, vec![None; 3]);
        let (o, _) = e.step(Action::ALL[4]);
        assert_eq!(split_observation(&o, 900).1, vec![Some(4), None, None]);
        e.step(Action::ALL[1]);
        let (o, _) = e.step(Action::ALL[9]);
        assert_eq!(&o[n..], &[9, 1, 4]);
        let (o, _) = e.step(Action::ALL[0]);
        assert_eq!(&o[n..], &[0, 9, 1], "the oldest drops out");
        // The coordinator's path: a decision joins the history; None forgets it.
        e.set_prev_action(Some(Action::ALL[6]));
        assert_eq!(&e.teleport(&e.pose())[n..], &[6, 0, 9]);
        e.set_prev_action(None);
        assert_eq!(&e.observation()[n..], &[NO_ACTION; 3]);
        assert!(EnvConfig { prev_actions: 4, ..cfg }.validate().is_err());
        assert!(EnvConfig { prev_actions: 0, ..cfg }.validate().is_err());
    }

    #[test]
    fn the_fixed_turn_labels_turn_one_way_above_the_threshold_only() {
        let mut e = env(false, StdView::Psl);
        let g = e.goal;
        let turned = |deg: f64| g.compose(&Action::RotZPos.transform(0.0, deg.to_radians()));
        for deg in [-150.0, -90.0, -50.0, 50.0, 90.0, 150.0] {
            e.reset_at(turned(deg));
            assert_eq!(e.supervised_action_turning(45.0), Action::RotZPos, "{deg}°");
            // The supervised policy turns back the short way.
            let short = if deg > 0.0 { Action::RotZNeg } else { Action::RotZPos };
            assert_eq!(e.supervised_action(), short, "{deg}°");
        }
        for deg in [-30.0, 30.0] {
            e.reset_at(turned(deg));
            assert_eq!(e.supervised_action_turning(45.0), e.supervised_action(), "{deg}° is below the threshold");
            assert_eq!(e.supervised_action_turning(0.0), e.supervised_action(), "0 turns the option off");
        }
    }

    #[test]
    fn random_starts_are_upright_inside_the_central_region() {
        let e = env(false, StdView::Psl);
        let mut rng = Rng::new(5);
        let (bx, by) = e.bounds;
        for _ in 0..200 {
            let p = e.random_start(&mut rng);
            let fx = (p.translation[0] - bx[0]) / (bx[1] - bx[0]);
            let fy = (p.translation[1] - by[0]) / (by[1] - by[0]);
            assert!((0.3..=0.7).contains(&fx) && (0.2..=0.8).contains(&fy), "{fx} {fy}");
            assert!(p.tilt() < 1e-9);
            assert!((p.translation[2] - e.kin.skin.height(p.translation[0], p.translation[1])).abs() < 1e-12);
        }
    }
}

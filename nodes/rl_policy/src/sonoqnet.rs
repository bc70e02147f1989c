//! SonoQNet (DESIGN.md §5): SonoNet-16 features — 13 3×3 convolutions without bias, each with
//! BatchNorm and ReLU, channels [16,16,M,32,32,M,64,64,64,M,128,128,128,M,128,128,128] (×
//! `width`/16 for narrower nets) — then the adaptation head (1×1 conv → 64 + BN + ReLU, 1×1
//! conv → 10 + BN), global-average-pooled to 10 Q-values. No softmax.
//! Input: N × 4 × S × S images in [0, 1] (the 4-frame stack); output N × 10.
//! [`FrozenQNet`] is the inference form of a trained net: the same Q-values up to float
//! rounding, with BatchNorm folded into the convolutions and NHWC activations.

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Tensor};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// Input size S (150 for the paper).
    pub input: usize,
    /// Channels of the first block (16 = SonoNet-16).
    pub width: i64,
    /// A fifth input channel holding the image column (−0.5 left … +0.5 right), a departure
    /// from DESIGN.md §5 (CoordConv): global average pooling discards where a structure lies
    /// in the image, and a near-transverse image and its mirror image (the probe turned by
    /// 180°, which asks for the opposite turn) differ mainly in that.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub coord: bool,
    /// The previous action as a second input (one-hot, zeros at an episode start), added to
    /// the adaptation layer through a 10 → 64 linear map; a departure from DESIGN.md §5. On
    /// an image plateau (a near-transverse plane that hardly changes as the probe turns) the
    /// frames cannot tell which way the probe was turning; the previous action can.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub prev_action: bool,
    /// With `prev_action`: how many previous actions (most recent first, one 10-wide one-hot
    /// block each, so the map is 10·k → 64). With k = 3 there is one action per move between
    /// the 4 frames: the benchmark phantom is left–right symmetric, so the frames of a turn
    /// one way on one side of the spine equal those of the opposite turn on the other side,
    /// and only the actions tell the two apart (models/rl_policy/README.md).
    #[serde(default = "one", skip_serializing_if = "crate::env::is_one")]
    pub prev_actions: usize,
    /// The probe's heading (sin ψ, cos ψ of the newest frame's heading byte,
    /// `env::heading_byte`) as an input, added to the adaptation layer through a 2 → 64
    /// linear map; a departure from DESIGN.md §5. The image leaves the sign of the turn to
    /// the view ambiguous, and the robot's kinematics knows it (models/rl_policy/README.md).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub heading: bool,
}

fn one() -> usize {
    1
}

impl NetConfig {
    pub fn paper() -> NetConfig {
        NetConfig { input: 150, width: 16, coord: false, prev_action: false, prev_actions: 1, heading: false }
    }
    /// Bytes of one stacked frame (the image, and the heading byte with `heading`).
    pub fn frame_len(&self) -> usize {
        self.input * self.input + self.heading as usize
    }
    /// Width of the side input (`prev_action`'s one-hot blocks, then `heading`'s sin, cos).
    pub fn side_inputs(&self) -> usize {
        10 * self.prev_inputs() + 2 * self.heading as usize
    }
    /// The number of previous actions the net reads (0 without `prev_action`).
    pub fn prev_inputs(&self) -> usize {
        if self.prev_action { self.prev_actions } else { 0 }
    }
    pub fn validate(&self) -> Result<(), crate::Error> {
        if !(16..=1024).contains(&self.input) {
            return Err(crate::Error::Config(format!("input {} must be 16…1024 (four 2× poolings)", self.input)));
        }
        if !(2..=256).contains(&self.width) {
            return Err(crate::Error::Config(format!("width {} must be 2…256", self.width)));
        }
        if !(1..=crate::env::MAX_PREV_ACTIONS).contains(&self.prev_actions) {
            return Err(crate::Error::Config(format!("prev_actions must be 1…{}", crate::env::MAX_PREV_ACTIONS)));
        }
        Ok(())
    }
}

/// Feature plan in units of `width`: 0 = max-pool.
const PLAN: [i64; 17] = [1, 1, 0, 2, 2, 0, 4, 4, 4, 0, 8, 8, 8, 0, 8, 8, 8];

pub struct SonoQNet {
    pub config: NetConfig,
    layers: Vec<Option<(nn::Conv2D, nn::BatchNorm)>>,
    adapt: (nn::Conv2D, nn::BatchNorm),
    /// 10·k → 64 (no bias) for `prev_action`.
    prev: Option<Tensor>,
    /// 2 → 64 (no bias) for `heading`.
    heading: Option<Tensor>,
    score: (nn::Conv2D, nn::BatchNorm),
}

impl SonoQNet {
    pub fn new(vs: &nn::Path, config: NetConfig) -> Result<SonoQNet, crate::Error> {
        config.validate()?;
        let conv = |p: nn::Path, i, o, k| {
            let c = nn::ConvConfig { padding: if k == 3 { 1 } else { 0 }, bias: false, ..Default::default() };
            (nn::conv2d(&p / "conv", i, o, k, c), nn::batch_norm2d(&p / "bn", o, Default::default()))
        };
        let f = vs / "features";
        let mut c_in = 4 + config.coord as i64;
        let mut layers = vec![];
        for (i, &m) in PLAN.iter().enumerate() {
            if m == 0 {
                layers.push(None);
            } else {
                let c = m * config.width;
                layers.push(Some(conv(&f / i, c_in, c, 3)));
                c_in = c;
            }
        }
        let h = vs / "adaptation";
        let adapt = conv(&h / 0, c_in, 64, 1);
        let k = 10 * config.prev_inputs() as i64;
        let prev = config.prev_action.then(|| (&h / "prev").var("weight", &[64, k], nn::init::DEFAULT_KAIMING_UNIFORM));
        let heading =
            config.heading.then(|| (&h / "heading").var("weight", &[64, 2], nn::init::DEFAULT_KAIMING_UNIFORM));
        let score = conv(&h / 1, 64, 10, 1);
        Ok(SonoQNet { config, layers, adapt, prev, heading, score })
    }

    /// Q-values N × 10 of images N × 4 × S × S in [0, 1]; `side` (N × `side_inputs()`: the
    /// one-hot previous actions of [`prev_onehot`], then the heading's sin, cos; see
    /// [`to_inputs`]) is read by a `prev_action` or `heading` net and ignored otherwise.
    pub fn forward_t(&self, xs: &Tensor, side: Option<&Tensor>, train: bool) -> Tensor {
        let mut x = with_coord(xs - 0.5, self.config.coord);
        for l in &self.layers {
            x = match l {
                Some((c, bn)) => x.apply(c).apply_t(bn, train).relu(),
                None => x.max_pool2d_default(2),
            };
        }
        let mut x = x.apply(&self.adapt.0);
        if let Some(w) = side_weight(self.prev.as_ref(), self.heading.as_ref()) {
            x += side_term(side, &w, xs.size()[0]);
        }
        let x = x.apply_t(&self.adapt.1, train).relu();
        x.apply(&self.score.0).apply_t(&self.score.1, train).mean_dim(&[2i64, 3][..], false, tch::Kind::Float)
    }

    /// The inference form of this net with its current weights and BN statistics.
    pub fn freeze(&self) -> FrozenQNet {
        tch::no_grad(|| {
            // eval-mode BN: y = (x − μ)·γ/√(σ² + ε) + β, a per-channel affine map.
            let bn_scale = |bn: &nn::BatchNorm| {
                let eps = nn::BatchNormConfig::default().eps;
                match &bn.ws {
                    Some(g) => g / (&bn.running_var + eps).sqrt(),
                    None => (&bn.running_var + eps).sqrt().reciprocal(),
                }
            };
            let fold = |(c, bn): &(nn::Conv2D, nn::BatchNorm)| {
                let scale = bn_scale(bn);
                let shift = match &bn.bs {
                    Some(b) => b - &bn.running_mean * &scale,
                    None => -(&bn.running_mean * &scale),
                };
                let w = &c.ws * scale.view([-1, 1, 1, 1]);
                (w.detach().contiguous(), shift.detach().contiguous())
            };
            let adapt = fold(&self.adapt);
            // The BN scale of the adaptation layer applies to the side term too.
            let side = side_weight(self.prev.as_ref(), self.heading.as_ref())
                .map(|w| (w * bn_scale(&self.adapt.1).view([-1, 1])).detach().contiguous());
            FrozenQNet {
                config: self.config,
                layers: self.layers.iter().map(|l| l.as_ref().map(fold)).collect(),
                adapt,
                side,
                score: fold(&self.score),
            }
        })
    }

    /// Size of the score maps for this input (9 × 9 at 150).
    pub fn score_map_size(&self) -> i64 {
        let mut s = self.config.input as i64;
        for _ in 0..4 {
            s /= 2;
        }
        s
    }
}

/// A trained SonoQNet for inference (see [`SonoQNet::freeze`]): 1.2–1.8× faster than
/// `forward_t` at batch 1 on one AVX2 core (`sononav bench policy`), because oneDNN's NHWC
/// kernels beat NCHW there and the folded BN saves a pass per layer.
pub struct FrozenQNet {
    pub config: NetConfig,
    /// (weight O × I × k × k, bias O) per convolution; None = max-pool.
    layers: Vec<Option<(Tensor, Tensor)>>,
    adapt: (Tensor, Tensor),
    /// 64 × `side_inputs()`, BN-scaled, for `prev_action` and `heading`.
    side: Option<Tensor>,
    score: (Tensor, Tensor),
}

impl FrozenQNet {
    /// Q-values N × 10 of images N × 4 × S × S in [0, 1] (`side` as in
    /// [`SonoQNet::forward_t`]).
    pub fn forward(&self, xs: &Tensor, side: Option<&Tensor>) -> Tensor {
        tch::no_grad(|| {
            let conv =
                |x: &Tensor, (w, b): &(Tensor, Tensor), pad: i64| x.conv2d(w, Some(b), [1, 1], [pad, pad], [1, 1], 1);
            let mut x = channels_last(&with_coord(xs - 0.5, self.config.coord));
            for l in &self.layers {
                x = match l {
                    Some(wb) => conv(&x, wb, 1).relu_(),
                    None => x.max_pool2d_default(2),
                };
            }
            let mut x = conv(&x, &self.adapt, 0);
            if let Some(w) = &self.side {
                x += side_term(side, w, xs.size()[0]);
            }
            let x = x.relu_();
            conv(&x, &self.score, 0).mean_dim(&[2i64, 3][..], false, tch::Kind::Float)
        })
    }
}

/// The side weight 64 × `side_inputs()`: the previous-action map, then the heading's.
fn side_weight(prev: Option<&Tensor>, heading: Option<&Tensor>) -> Option<Tensor> {
    side_input(prev.map(Tensor::shallow_clone), heading.map(Tensor::shallow_clone))
}

/// The side term N × 64 × 1 × 1 of a `prev_action` or `heading` net (zeros where `side` is
/// missing).
fn side_term(prev: Option<&Tensor>, w: &Tensor, n: i64) -> Tensor {
    match prev {
        Some(p) => p.matmul(&w.tr()).view([n, -1, 1, 1]),
        None => Tensor::zeros([n, w.size()[0], 1, 1], (tch::Kind::Float, w.device())),
    }
}

/// One-hot previous actions N × 10·k of N rows of `k` actions each, `prevs` row after row
/// (a block of zeros for None).
pub fn prev_onehot(prevs: &[Option<usize>], k: usize, device: Device) -> Tensor {
    assert!(k > 0 && prevs.len().is_multiple_of(k), "{} previous actions are not rows of {k}", prevs.len());
    let mut v = vec![0f32; prevs.len() * 10];
    for (i, p) in prevs.iter().enumerate() {
        if let Some(a) = p.filter(|&a| a < 10) {
            v[i * 10 + a] = 1.0;
        }
    }
    Tensor::from_slice(&v).view([(prevs.len() / k) as i64, 10 * k as i64]).to_device(device)
}

/// Appends the column channel (−0.5 … +0.5 across the width) when `coord` is set.
fn with_coord(x: Tensor, coord: bool) -> Tensor {
    if !coord {
        return x;
    }
    let [n, _, h, w] = x.size()[..] else { panic!("input must be N × C × H × W") };
    let ramp =
        Tensor::linspace(-0.5, 0.5, w, (tch::Kind::Float, x.device())).view([1, 1, 1, w]).expand([n, 1, h, w], false);
    Tensor::cat(&[x, ramp], 1)
}

/// The same N × C × H × W tensor with NHWC strides, which torch's convolutions then keep.
fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// N observations' frames (u8, N × 4 × `cfg.frame_len()`, each frame its image and, for a
/// `heading` net, its heading byte) → the images N × 4 × S × S in [0, 1] and, for a
/// `heading` net, N × 2 (sin ψ, cos ψ) of each observation's newest frame.
pub fn to_inputs(frames: &[u8], n: usize, cfg: &NetConfig, device: Device) -> (Tensor, Option<Tensor>) {
    if !cfg.heading {
        return (to_input(frames, n, cfg.input, device), None);
    }
    let (fl, s) = (cfg.frame_len() as i64, cfg.input as i64);
    assert_eq!(frames.len() as i64, n as i64 * 4 * fl, "observations must be N × 4 frames of {fl} bytes");
    let t = Tensor::from_slice(frames).view([n as i64, 4, fl]).to_device(device);
    let images = t.narrow(2, 0, s * s).reshape([n as i64, 4, s, s]).to_kind(tch::Kind::Float) / 255.0;
    let psi = t.select(1, 3).select(1, fl - 1).to_kind(tch::Kind::Double) * (std::f64::consts::TAU / 256.0);
    (images, Some(Tensor::stack(&[psi.sin(), psi.cos()], 1).to_kind(tch::Kind::Float)))
}

/// The side input of [`SonoQNet::forward_t`]: the previous actions' one-hot blocks, then
/// the heading's (sin, cos), whichever the net reads.
pub fn side_input(prev: Option<Tensor>, heading: Option<Tensor>) -> Option<Tensor> {
    match (prev, heading) {
        (Some(p), Some(h)) => Some(Tensor::cat(&[p, h], 1)),
        (p, h) => p.or(h),
    }
}

/// Images (u8, N × 4 × S × S flattened) → a float tensor in [0, 1] on `device`.
pub fn to_input(obs: &[u8], n: usize, size: usize, device: Device) -> Tensor {
    assert_eq!(obs.len(), n * 4 * size * size, "observations must be N × 4 × S × S");
    (Tensor::from_slice(obs).view([n as i64, 4, size as i64, size as i64]).to_device(device).to_kind(tch::Kind::Float))
        / 255.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::OptimizerConfig;

    #[test]
    fn paper_net_gives_10_q_values_from_9x9_score_maps() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = SonoQNet::new(&vs.root(), NetConfig::paper()).unwrap();
        assert_eq!(net.score_map_size(), 9);
        let x = Tensor::rand([2, 4, 150, 150], (tch::Kind::Float, Device::Cpu));
        let q = tch::no_grad(|| net.forward_t(&x, None, false));
        assert_eq!(q.size(), [2, 10]);
        // 13 convolutions in the features, none with a bias; 2 in the head.
        let vars = vs.variables();
        let convs = vars.keys().filter(|k| k.starts_with("features.") && k.ends_with("conv.weight")).count();
        assert_eq!(convs, 13);
        assert!(!vars.keys().any(|k| k.ends_with("conv.bias")));
        assert_eq!(vars["adaptation.1.conv.weight"].size(), [10, 64, 1, 1]);
        assert_eq!(vars["features.16.conv.weight"].size(), [128, 128, 3, 3]);
    }

    #[test]
    fn channels_last_keeps_shape_and_values() {
        let x = Tensor::rand([3, 4, 48, 48], (tch::Kind::Float, Device::Cpu));
        let xl = channels_last(&x);
        assert_eq!(xl.size(), x.size());
        assert_eq!(xl.stride(), [48 * 48 * 4, 1, 48 * 4, 4]);
        assert_eq!(f64::try_from((&xl - &x).abs().max()).unwrap(), 0.0);
    }

    #[test]
    fn frozen_net_gives_the_q_values_of_the_eval_mode_net() {
        frozen_matches_eval_mode(false, false, 1, false);
    }

    #[test]
    fn frozen_net_with_the_column_channel_gives_the_q_values_of_the_eval_mode_net() {
        frozen_matches_eval_mode(true, false, 1, false);
    }

    #[test]
    fn frozen_net_with_the_previous_action_gives_the_q_values_of_the_eval_mode_net() {
        frozen_matches_eval_mode(false, true, 1, false);
        frozen_matches_eval_mode(false, true, 3, false);
    }

    #[test]
    fn frozen_net_with_the_heading_gives_the_q_values_of_the_eval_mode_net() {
        frozen_matches_eval_mode(false, false, 1, true);
        frozen_matches_eval_mode(false, true, 3, true);
    }

    fn frozen_matches_eval_mode(coord: bool, prev_action: bool, k: usize, heading: bool) {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let cfg = NetConfig { input: 48, width: 4, coord, prev_action, prev_actions: k, heading };
        let net = SonoQNet::new(&vs.root(), cfg).unwrap();
        let heads = |n: usize| heading.then(|| Tensor::rand([n as i64, 2], (tch::Kind::Float, Device::Cpu)));
        let prevs = |n: usize| {
            let p: Vec<Option<usize>> = (0..n * k).map(|i| if i % 4 == 0 { None } else { Some(i % 10) }).collect();
            let side = side_input(prev_action.then(|| prev_onehot(&p, k, Device::Cpu)), heads(n));
            side.unwrap_or_else(|| prev_onehot(&p, k, Device::Cpu))
        };
        assert_eq!(vs.variables()["features.0.conv.weight"].size(), [4, 4 + coord as i64, 3, 3]);
        // A few train-mode passes move the BN statistics and some affine parameters away from
        // their (0, 1, 1, 0) start, so that the fold is tested on non-trivial values.
        let mut opt = nn::Sgd::default().build(&vs, 0.05).unwrap();
        for _ in 0..5 {
            let x = Tensor::rand([8, 4, 48, 48], (tch::Kind::Float, Device::Cpu)) * 2.0;
            let loss = net.forward_t(&x, Some(&prevs(8)), true).pow_tensor_scalar(2).mean(tch::Kind::Float);
            opt.backward_step(&loss);
        }
        let bn = &vs.variables()["features.0.bn.running_mean"];
        assert!(f64::try_from(bn.abs().max()).unwrap() > 1e-3, "BN statistics moved");
        let x = Tensor::rand([3, 4, 48, 48], (tch::Kind::Float, Device::Cpu));
        let p = prevs(3);
        let want = tch::no_grad(|| net.forward_t(&x, Some(&p), false));
        let got = net.freeze().forward(&x, Some(&p));
        assert_eq!(got.size(), [3, 10]);
        let tol = 1e-5 * f64::try_from(want.abs().max()).unwrap().max(1.0);
        let d = f64::try_from((&got - &want).abs().max()).unwrap();
        assert!(d <= tol, "frozen and eval-mode Q-values differ by {d} (tolerance {tol})");
        if heading {
            assert_eq!(vs.variables()["adaptation.heading.weight"].size(), [64, 2]);
            assert_eq!(p.size(), [3, cfg.side_inputs() as i64]);
            // The heading alone moves the Q-values.
            let p2 = p.copy();
            let _ = p2.narrow(1, cfg.side_inputs() as i64 - 2, 2).fill_(0.7);
            let moved = f64::try_from((net.freeze().forward(&x, Some(&p2)) - &got).abs().max()).unwrap();
            assert!(moved > 1e-4, "the heading had no effect ({moved})");
        }
        if prev_action && !heading {
            // The previous action changes the Q-values; a missing one is the zero vector.
            assert_eq!(vs.variables()["adaptation.prev.weight"].size(), [64, 10 * k as i64]);
            // Each block counts: changing only the oldest action moves the Q-values.
            let mut o: Vec<Option<usize>> = vec![Some(2); 3 * k];
            let base = net.freeze().forward(&x, Some(&prev_onehot(&o, k, Device::Cpu)));
            o[3 * k - 1] = Some(8);
            let moved =
                f64::try_from((net.freeze().forward(&x, Some(&prev_onehot(&o, k, Device::Cpu))) - &base).abs().max())
                    .unwrap();
            assert!(moved > 1e-4, "the oldest previous action had no effect ({moved})");
            let none = prev_onehot(&vec![None; 3 * k], k, Device::Cpu);
            let a = net.freeze().forward(&x, Some(&none));
            let b = net.freeze().forward(&x, None);
            assert_eq!(f64::try_from((a - b).abs().max()).unwrap(), 0.0);
        }
    }

    #[test]
    fn heading_frames_split_into_images_and_the_newest_frames_heading() {
        let cfg = NetConfig { input: 16, width: 2, coord: false, prev_action: false, prev_actions: 1, heading: true };
        let fl = cfg.frame_len();
        assert_eq!(fl, 257);
        // Two observations; frame j of observation i is filled with 10·i + j, heading byte 64·j.
        let mut obs = vec![];
        for i in 0..2u8 {
            for j in 0..4u8 {
                obs.extend(std::iter::repeat_n(10 * i + j, 256));
                obs.push(if i == 1 && j == 3 { 128 } else { 64 * j });
            }
        }
        let (x, h) = to_inputs(&obs, 2, &cfg, Device::Cpu);
        assert_eq!(x.size(), [2, 4, 16, 16]);
        let px = |i: i64, j: i64| f64::try_from(x.get(i).get(j).get(5).get(7)).unwrap() * 255.0;
        assert!((px(1, 2) - 12.0).abs() < 1e-3 && (px(0, 3) - 3.0).abs() < 1e-3);
        let h: Vec<f32> = Vec::try_from(h.unwrap().view([-1])).unwrap();
        // Newest frames: 192/256 of a turn (270°) and 128/256 (180°).
        let want = [-1.0f32, 0.0, 0.0, -1.0];
        assert!(h.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{h:?}");
        // A plain net reads the same bytes as it always did.
        let plain = NetConfig { heading: false, ..cfg };
        assert!(to_inputs(&obs[..2 * 4 * 256], 2, &plain, Device::Cpu).1.is_none());
    }

    #[test]
    fn the_column_channel_ramps_across_the_width_and_old_configs_lack_it() {
        let x = Tensor::zeros([2, 4, 3, 5], (tch::Kind::Float, Device::Cpu));
        let y = with_coord(x.shallow_clone(), true);
        assert_eq!(y.size(), [2, 5, 3, 5]);
        let ramp: Vec<f32> = Vec::try_from(y.get(1).get(4).get(2)).unwrap();
        assert_eq!(ramp, [-0.5, -0.25, 0.0, 0.25, 0.5]);
        assert_eq!(with_coord(x, false).size(), [2, 4, 3, 5]);
        // Policies saved before the option (no `coord` key) load as the paper's 4-channel net.
        let old: NetConfig = serde_yaml::from_str("input: 75\nwidth: 8\n").unwrap();
        assert!(!old.coord);
        assert_eq!(serde_yaml::to_string(&old).unwrap(), "input: 75\nwidth: 8\n");
    }
}

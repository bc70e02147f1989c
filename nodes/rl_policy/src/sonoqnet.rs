//! SonoQNet (DESIGN.md §5): SonoNet-16 features — 13 3×3 convolutions without bias, each with
//! BatchNorm and ReLU, channels [16,16,M,32,32,M,64,64,64,M,128,128,128,M,128,128,128] (×
//! `width`/16 for narrower nets) — then the adaptation head (1×1 conv → 64 + BN + ReLU, 1×1
//! conv → 10 + BN), global-average-pooled to 10 Q-values. No softmax.
//! Input: N × 4 × S × S images in [0, 1] (the 4-frame stack); output N × 10.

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
}

impl NetConfig {
    pub fn paper() -> NetConfig {
        NetConfig { input: 150, width: 16 }
    }
    pub fn validate(&self) -> Result<(), String> {
        if !(16..=1024).contains(&self.input) {
            return Err(format!("input {} must be 16…1024 (four 2× poolings)", self.input));
        }
        if !(2..=256).contains(&self.width) {
            return Err(format!("width {} must be 2…256", self.width));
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
    score: (nn::Conv2D, nn::BatchNorm),
}

impl SonoQNet {
    pub fn new(vs: &nn::Path, config: NetConfig) -> Result<SonoQNet, String> {
        config.validate()?;
        let conv = |p: nn::Path, i, o, k| {
            let c = nn::ConvConfig { padding: if k == 3 { 1 } else { 0 }, bias: false, ..Default::default() };
            (nn::conv2d(&p / "conv", i, o, k, c), nn::batch_norm2d(&p / "bn", o, Default::default()))
        };
        let f = vs / "features";
        let mut c_in = 4;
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
        let score = conv(&h / 1, 64, 10, 1);
        Ok(SonoQNet { config, layers, adapt, score })
    }

    /// Q-values N × 10 of images N × 4 × S × S in [0, 1].
    pub fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let mut x = xs - 0.5;
        for l in &self.layers {
            x = match l {
                Some((c, bn)) => x.apply(c).apply_t(bn, train).relu(),
                None => x.max_pool2d_default(2),
            };
        }
        let x = x.apply(&self.adapt.0).apply_t(&self.adapt.1, train).relu();
        x.apply(&self.score.0).apply_t(&self.score.1, train).mean_dim(&[2i64, 3][..], false, tch::Kind::Float)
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

/// Images (u8, N × 4 × S × S flattened) → a float tensor in [0, 1] on `device`.
pub fn to_input(obs: &[u8], n: usize, size: usize, device: Device) -> Tensor {
    assert_eq!(obs.len(), n * 4 * size * size, "observations must be N × 4 × S × S");
    (Tensor::from_slice(obs).view([n as i64, 4, size as i64, size as i64]).to_device(device).to_kind(tch::Kind::Float))
        / 255.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_net_gives_10_q_values_from_9x9_score_maps() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = SonoQNet::new(&vs.root(), NetConfig::paper()).unwrap();
        assert_eq!(net.score_map_size(), 9);
        let x = Tensor::rand([2, 4, 150, 150], (tch::Kind::Float, Device::Cpu));
        let q = tch::no_grad(|| net.forward_t(&x, false));
        assert_eq!(q.size(), [2, 10]);
        // 13 convolutions in the features, none with a bias; 2 in the head.
        let vars = vs.variables();
        let convs = vars.keys().filter(|k| k.starts_with("features.") && k.ends_with("conv.weight")).count();
        assert_eq!(convs, 13);
        assert!(!vars.keys().any(|k| k.ends_with("conv.bias")));
        assert_eq!(vars["adaptation.1.conv.weight"].size(), [10, 64, 1, 1]);
        assert_eq!(vars["features.16.conv.weight"].size(), [128, 128, 3, 3]);
    }
}

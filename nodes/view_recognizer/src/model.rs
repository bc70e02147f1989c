//! The recognizer networks in tch: VGG-16 with a 4-way head (`paper`; torchvision layer names,
//! so ImageNet weights converted to safetensors load by name) and a small VGG-style backbone
//! (`cpu`). Input: N × 3 × S × S in [0, 1] (the MSF channels); output: N × 4 logits.

use serde::{Deserialize, Serialize};
use tch::nn::{self, ModuleT};
use tch::{Device, Kind, Tensor};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// VGG-16 (13 convolutions with bias, 3 fully connected layers, the last one 4-way).
    Vgg16,
    /// Four blocks of 3×3 conv + BatchNorm + ReLU (two convs in the last two), max-pool after
    /// each, average pool to a `grid` × `grid` map (1 = global), dropout, 4-way linear.
    Small,
}

/// Everything needed to rebuild a trained network; stored beside its weights as YAML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub arch: Arch,
    /// Network input size S (images are MSF-resized to S × S).
    pub input: usize,
    /// Multi-scale fusion channels (false = the full image in all three channels).
    pub msf: bool,
    /// Channels of the first block of the small backbone (ignored for VGG-16).
    pub width: i64,
    /// The small backbone's pooled map before the head, `grid` × `grid` cells (1 = global
    /// average pooling; more keeps where in the image a structure lies, as VGG-16's 7 × 7
    /// does). Ignored for VGG-16.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub grid: i64,
    /// Added to the background logit at inference ([`Net::probabilities`], so the node and
    /// the coordinator too): a prior correction for the class weights of training, chosen on
    /// held-out subjects afterwards ([`crate::train::calibrate_background`]); 0 = none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub background_logit: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn one() -> i64 {
    1
}

fn is_one(g: &i64) -> bool {
    *g == 1
}

impl ModelConfig {
    pub fn validate(&self) -> Result<(), crate::Error> {
        let min = match self.arch {
            Arch::Vgg16 => 32,
            Arch::Small => 16,
        };
        if self.input < min || self.input > 1024 {
            return Err(crate::Error::Config(format!(
                "input size {} must be {min}…1024 for {:?}",
                self.input, self.arch
            )));
        }
        if self.arch == Arch::Small && !(4..=512).contains(&self.width) {
            return Err(crate::Error::Config(format!("width {} must be 4…512", self.width)));
        }
        // Four 2× poolings leave an input/16 map; the grid cannot be finer.
        let max_grid = (self.input as i64 / 16).max(1);
        if self.arch == Arch::Small && !(1..=max_grid).contains(&self.grid) {
            return Err(crate::Error::Config(format!(
                "grid {} must be 1…{max_grid} for input {}",
                self.grid, self.input
            )));
        }
        Ok(())
    }
}

enum Layer {
    Conv(Box<(nn::Conv2D, Option<nn::BatchNorm>)>),
    Pool,
}

/// A recognizer network and its variables.
pub struct Net {
    pub config: ModelConfig,
    pub vs: nn::VarStore,
    layers: Vec<Layer>,
    fc: Vec<nn::Linear>,
    head: nn::Linear,
}

/// Input normalisation (ImageNet's grey mean and spread, so pre-trained VGG weights fit).
const MEAN: f64 = 0.449;
const STD: f64 = 0.226;

const VGG16: [i64; 18] = [64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512, 0];

impl Net {
    pub fn new(config: ModelConfig, device: Device) -> Result<Net, crate::Error> {
        config.validate()?;
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let mut layers = vec![];
        let mut fc = vec![];
        let head;
        match config.arch {
            Arch::Vgg16 => {
                let f = &root / "features";
                let (mut c_in, mut idx) = (3i64, 0usize);
                for &c in &VGG16 {
                    if c == 0 {
                        layers.push(Layer::Pool);
                        idx += 1;
                    } else {
                        let cfg = nn::ConvConfig { padding: 1, ..Default::default() };
                        layers.push(Layer::Conv(Box::new((nn::conv2d(&f / idx, c_in, c, 3, cfg), None))));
                        c_in = c;
                        idx += 2; // conv, ReLU
                    }
                }
                let cl = &root / "classifier";
                fc.push(nn::linear(&cl / 0, 512 * 7 * 7, 4096, Default::default()));
                fc.push(nn::linear(&cl / 3, 4096, 4096, Default::default()));
                head = nn::linear(&root / "head", 4096, 4, Default::default());
            }
            Arch::Small => {
                let w = config.width;
                let plan: [(i64, usize); 4] = [(w, 1), (2 * w, 1), (4 * w, 2), (4 * w, 2)];
                let mut c_in = 3;
                for (b, (c, n)) in plan.iter().enumerate() {
                    for k in 0..*n {
                        let p = &root / format!("block{b}") / k;
                        let cfg = nn::ConvConfig { padding: 1, bias: false, ..Default::default() };
                        let conv = nn::conv2d(&p / "conv", c_in, *c, 3, cfg);
                        let bn = nn::batch_norm2d(&p / "bn", *c, Default::default());
                        layers.push(Layer::Conv(Box::new((conv, Some(bn)))));
                        c_in = *c;
                    }
                    layers.push(Layer::Pool);
                }
                head = nn::linear(&root / "head", c_in * config.grid * config.grid, 4, Default::default());
            }
        }
        Ok(Net { config, vs, layers, fc, head })
    }

    /// Logits of a batch N × 3 × S × S (values 0–1).
    pub fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let mut x = (xs - MEAN) / STD;
        for l in &self.layers {
            x = match l {
                Layer::Conv(l) => {
                    let (c, bn) = &**l;
                    let y = x.apply(c);
                    match bn {
                        Some(bn) => y.apply_t(bn, train).relu(),
                        None => y.relu(),
                    }
                }
                Layer::Pool => x.max_pool2d_default(2),
            };
        }
        match self.config.arch {
            Arch::Vgg16 => {
                let mut x = x.adaptive_avg_pool2d([7, 7]).flatten(1, -1);
                for f in &self.fc {
                    x = f.forward_t(&x, train).relu().dropout(0.5, train);
                }
                x.apply(&self.head)
            }
            Arch::Small => {
                let g = self.config.grid;
                x.adaptive_avg_pool2d([g, g]).flatten(1, -1).dropout(0.2, train).apply(&self.head)
            }
        }
    }

    /// Class probabilities (softmax), eval mode, no gradient: N × 4.
    pub fn probabilities(&self, xs: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let logits = self.forward_t(xs, false);
            let b = self.config.background_logit;
            let logits = if b == 0.0 {
                logits
            } else {
                logits + Tensor::from_slice(&[0.0f32, 0.0, 0.0, b as f32]).to_device(xs.device())
            };
            logits.softmax(-1, Kind::Float)
        })
    }

    pub fn parameters(&self) -> i64 {
        self.vs.trainable_variables().iter().map(|t| t.numel() as i64).sum()
    }

    /// Saves `<stem>.safetensors` and `<stem>.yaml` (the config).
    pub fn save(&self, stem: &std::path::Path) -> Result<(), crate::Error> {
        let w = stem.with_extension("safetensors");
        self.vs.save(&w).map_err(|e| crate::Error::file(&w)(e.to_string()))?;
        let y = stem.with_extension("yaml");
        let text = serde_yaml::to_string(&self.config)?;
        std::fs::write(&y, text).map_err(crate::Error::io(&y))
    }

    /// Loads a network saved by [`Net::save`] from `<stem>.yaml` + `<stem>.safetensors`.
    pub fn load(stem: &std::path::Path, device: Device) -> Result<Net, crate::Error> {
        let y = stem.with_extension("yaml");
        let text = std::fs::read_to_string(&y).map_err(crate::Error::io(&y))?;
        let config: ModelConfig = serde_yaml::from_str(&text).map_err(|e| crate::Error::file(&y)(e.to_string()))?;
        let mut net = Net::new(config, device).map_err(|e| crate::Error::file(&y)(e.to_string()))?;
        let w = stem.with_extension("safetensors");
        net.vs.load(&w).map_err(|e| crate::Error::file(&w)(e.to_string()))?;
        Ok(net)
    }

    /// Loads ImageNet VGG-16 weights (torchvision names, safetensors) into the matching layers;
    /// returns how many tensors were missing from the file (the 4-way head always is).
    pub fn load_imagenet(&mut self, path: &std::path::Path) -> Result<usize, crate::Error> {
        if self.config.arch != Arch::Vgg16 {
            return Err(crate::Error::Config("ImageNet weights fit the paper preset (VGG-16) only".into()));
        }
        let missing = self.vs.load_partial(path).map_err(|e| crate::Error::file(path)(e.to_string()))?;
        Ok(missing.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_a_save_load_round_trip() {
        let cfg = ModelConfig { arch: Arch::Small, input: 48, msf: true, width: 8, grid: 1, background_logit: 0.0 };
        let net = Net::new(cfg.clone(), Device::Cpu).unwrap();
        let x = Tensor::rand([2, 3, 48, 48], (Kind::Float, Device::Cpu));
        let p = net.probabilities(&x);
        assert_eq!(p.size(), [2, 4]);
        let sums = Vec::<f32>::try_from(p.sum_dim_intlist(1, false, Kind::Float)).unwrap();
        assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5));
        let dir = std::env::temp_dir().join(format!("vr_model_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        net.save(&dir.join("m")).unwrap();
        let back = Net::load(&dir.join("m"), Device::Cpu).unwrap();
        assert_eq!(back.config, cfg);
        let q = back.probabilities(&x);
        assert!(f64::try_from((p - q).abs().max()).unwrap() < 1e-6);
        // A truncated weights file is a clear error.
        let w = dir.join("m.safetensors");
        let bytes = std::fs::read(&w).unwrap();
        std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
        assert!(Net::load(&dir.join("m"), Device::Cpu).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_pooling_grid_keeps_a_map_per_cell_and_old_configs_pool_globally() {
        let cfg = ModelConfig { arch: Arch::Small, input: 48, msf: true, width: 4, grid: 3, background_logit: 0.0 };
        let net = Net::new(cfg.clone(), Device::Cpu).unwrap();
        // 4 · width channels in the last block, 3 × 3 cells each.
        assert_eq!(net.vs.variables()["head.weight"].size(), [4, 16 * 9]);
        let x = Tensor::rand([2, 3, 48, 48], (Kind::Float, Device::Cpu));
        assert_eq!(net.probabilities(&x).size(), [2, 4]);
        // 48 px leave a 3 × 3 map after four poolings: a 4 × 4 grid is refused.
        assert!(ModelConfig { grid: 4, ..cfg }.validate().is_err());
        // Models saved before the option (no `grid` key) load with global pooling.
        let old: ModelConfig = serde_yaml::from_str("arch: small\ninput: 75\nmsf: true\nwidth: 16\n").unwrap();
        assert_eq!(old.grid, 1);
        assert!(!serde_yaml::to_string(&old).unwrap().contains("grid"));
    }

    #[test]
    fn vgg16_has_torchvisions_layer_names() {
        let net = Net::new(
            ModelConfig { arch: Arch::Vgg16, input: 32, msf: true, width: 0, grid: 1, background_logit: 0.0 },
            Device::Cpu,
        )
        .unwrap();
        let names: Vec<String> = net.vs.variables().into_keys().collect();
        for n in ["features.0.weight", "features.28.bias", "classifier.0.weight", "classifier.3.weight", "head.weight"]
        {
            assert!(names.iter().any(|k| k == n), "{n} missing in {names:?}");
        }
        assert_eq!(names.iter().filter(|n| n.starts_with("features.") && n.ends_with(".weight")).count(), 13);
    }
}

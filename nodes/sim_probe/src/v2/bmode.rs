//! A B-mode model of a convex probe, scan line by scan line: along each beam, seeded
//! tissue-dependent scatterers and specular echoes at interfaces (the impedance contrast times
//! a factor that falls with the angle of incidence), attenuation per tissue and transmission
//! loss (so bone shadows what lies beyond it), residual clutter and receiver noise; a
//! depth-dependent point-spread function (axial pulse, lateral beam width widening away from
//! the focus); time-gain compensation and log compression to 8 bits; nothing in the gel.
//!
//! Units: mm, MHz, dB/(cm·MHz) for attenuation, MRayl for impedance. Probe frame as DESIGN.md
//! §3: +z the beam, +y along the array, origin at the centre of the transducer face.

use super::anatomy::{Labels, tissue};
use crate::geom::{Pose, Vec3, dot};
use crate::noise::mix;
use serde::{Deserialize, Serialize};

/// Acoustic properties of one tissue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Props {
    /// Impedance, MRayl.
    pub impedance: f64,
    /// Attenuation, dB / (cm · MHz).
    pub attenuation: f64,
    /// Backscatter strength (relative intensity; muscle ≈ 1).
    pub scatter: f64,
    /// Specular share of an interface echo entering this tissue (the rest is diffuse).
    pub specular: f64,
}

/// Per label (see [`tissue`]); textbook values (e.g. Szabo, Diagnostic Ultrasound Imaging,
/// App. B; Hedrick et al., Table 1-2): impedances 1.38 (fat) – 7.8 (cortical bone) MRayl,
/// attenuation 0.6 (fat), ~1 (muscle), ~20 (bone) dB/(cm·MHz).
pub const PROPS: [Props; tissue::COUNT] = [
    Props { impedance: 1.52, attenuation: 0.0, scatter: 0.0, specular: 1.0 }, // gel
    Props { impedance: 1.70, attenuation: 1.5, scatter: 2.2, specular: 0.5 }, // skin
    Props { impedance: 1.38, attenuation: 0.6, scatter: 0.25, specular: 0.5 }, // fat
    Props { impedance: 1.62, attenuation: 1.0, scatter: 2.5, specular: 0.5 }, // septum
    Props { impedance: 1.72, attenuation: 1.5, scatter: 3.0, specular: 0.7 }, // fascia
    Props { impedance: 1.65, attenuation: 1.0, scatter: 1.0, specular: 0.5 }, // muscle
    Props { impedance: 1.75, attenuation: 1.5, scatter: 2.5, specular: 0.6 }, // ligament
    Props { impedance: 1.68, attenuation: 1.2, scatter: 2.0, specular: 0.7 }, // dura
    Props { impedance: 1.50, attenuation: 0.02, scatter: 0.01, specular: 0.7 }, // CSF
    Props { impedance: 7.80, attenuation: 20.0, scatter: 0.3, specular: 0.4 }, // bone
    Props { impedance: 1.62, attenuation: 1.0, scatter: 0.6, specular: 0.5 }, // disc
];

/// The probe and the imaging chain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvexProbe {
    /// Radius of the curved face, mm.
    pub radius: f64,
    /// Half of the sector angle, degrees.
    pub half_angle_deg: f64,
    /// Imaging depth below the face, mm.
    pub depth: f64,
    pub lines: usize,
    /// Sample spacing along a beam, mm.
    pub axial_step: f64,
    /// Centre frequency, MHz.
    pub frequency: f64,
    /// Axial pulse envelope σ, mm.
    pub axial_sigma: f64,
    /// Lateral beam σ at the focus, mm, and the focal depth below the face.
    pub lateral_sigma: f64,
    pub focus: f64,
    /// Depth over which the beam widens by √2 away from the focus, mm.
    pub rayleigh: f64,
    /// Elevation correlation length of the scatterers (slice thickness), mm.
    pub elevation: f64,
}

impl Default for ConvexProbe {
    /// A C5-1-like curvilinear probe: 60° sector, 90 mm deep, 3.5 MHz, 192 beams.
    fn default() -> Self {
        ConvexProbe {
            radius: 50.0,
            half_angle_deg: 30.0,
            depth: 90.0,
            lines: 192,
            axial_step: 0.2,
            frequency: 3.5,
            axial_sigma: 0.3,
            lateral_sigma: 0.6,
            focus: 50.0,
            rayleigh: 35.0,
            elevation: 1.0,
        }
    }
}

impl ConvexProbe {
    pub fn samples(&self) -> usize {
        (self.depth / self.axial_step).round() as usize
    }
    pub fn line_angle(&self, l: usize) -> f64 {
        let ha = self.half_angle_deg.to_radians();
        -ha + (l as f64 + 0.5) * 2.0 * ha / self.lines as f64
    }
    pub fn validate(&self) -> Result<(), crate::SimError> {
        let pos = [self.radius, self.depth, self.axial_step, self.frequency, self.axial_sigma, self.lateral_sigma];
        if pos.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || self.lines < 2
            || !(1.0..89.0).contains(&self.half_angle_deg)
        {
            return Err(crate::SimError::Invalid(format!(
                "probe {self:?}: lengths must be positive, 2+ lines, half angle 1–89°"
            )));
        }
        Ok(())
    }
}

/// The receive chain: clutter, noise, TGC, gain and the grey map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Chain {
    /// Clutter (reverberation, side lobes) relative to the tissue echo, dB; it ignores shadows.
    pub clutter_db: f64,
    /// Receiver noise relative to unit tissue at the face, dB (TGC amplifies it with depth).
    pub noise_db: f64,
    /// TGC slope: dB / (cm · MHz), two-way compensation of this attenuation.
    pub tgc: f64,
    pub gain_db: f64,
    /// Displayed dynamic range, dB, and the grey map's exponent (> 1 darkens the lows).
    pub dynamic_range_db: f64,
    pub gamma: f64,
    /// Specular echo amplitude relative to diffuse tissue.
    pub specular_gain: f64,
    /// Whether TGC is applied (off for the closed-form tests).
    pub apply_tgc: bool,
}

impl Default for Chain {
    fn default() -> Self {
        Chain {
            clutter_db: -42.0,
            noise_db: -80.0,
            tgc: 0.75,
            gain_db: 0.0,
            dynamic_range_db: 75.0,
            gamma: 1.7,
            specular_gain: 40.0,
            apply_tgc: true,
        }
    }
}

/// What the beams travel through.
pub trait Medium: Sync {
    /// The tissue label at world p (mm) and its backscatter modulation (1 = the tissue's own).
    fn label(&self, p: Vec3) -> (u8, f32);
    /// The outward unit normal of label `t`'s region at p, if known.
    fn normal(&self, p: Vec3, t: u8) -> Option<Vec3>;
}

impl Medium for Labels {
    fn label(&self, p: Vec3) -> (u8, f32) {
        self.at_textured(p)
    }
    fn normal(&self, p: Vec3, t: u8) -> Option<Vec3> {
        Labels::normal(self, p, t, self.spacing)
    }
}

/// The echo-amplitude factor of an interface seen at `theta` (rad) between the beam and the
/// surface normal: a specular lobe (σ = 15°) plus a diffuse cos θ part (rough surfaces).
pub fn incidence_factor(theta: f64, specular: f64) -> f64 {
    let s = 15f64.to_radians();
    specular * (-(theta * theta) / (2.0 * s * s)).exp() + (1.0 - specular) * theta.cos().max(0.0)
}

/// Amplitude reflection coefficient between impedances.
pub fn reflection(z1: f64, z2: f64) -> f64 {
    (z2 - z1) / (z2 + z1)
}

/// Nepers per mm, one way, of an attenuation in dB/(cm·MHz) at `f` MHz.
pub fn nepers_per_mm(db_cm_mhz: f64, f: f64) -> f64 {
    db_cm_mhz * f / 8.685_889_6 / 10.0
}

/// A frame in beam coordinates: `lines × samples` envelope amplitudes (linear), line-major.
#[derive(Debug, Clone)]
pub struct PolarFrame {
    pub lines: usize,
    pub samples: usize,
    pub envelope: Vec<f32>,
    /// Whether each sample lies in the patient (below the skin contact).
    pub inside: Vec<bool>,
}

#[inline]
fn uniform_pm1(h: u64) -> f32 {
    ((h >> 40) as f32 / (1u64 << 23) as f32) - 1.0
}

/// Complex scatterer of the tissue at world p: fixed to the tissue on a fine in-plane lattice,
/// interpolated across the elevation so neighbouring frames see correlated speckle.
#[inline]
fn scatterer(seed: u64, p: Vec3, elev_axis: usize, fine: f64, elev: f64) -> (f32, f32) {
    let (a, b) = match elev_axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    // Offsets keep the casts' truncation a floor (world coordinates are above −1 m).
    const OFF: f64 = 1.0e6;
    let i = ((p[a] / fine + OFF + 0.5) as i64) as u64;
    let j = ((p[b] / fine + OFF + 0.5) as i64) as u64;
    let e = p[elev_axis] / elev + OFF;
    let ki = e as i64;
    let t = (e - ki as f64) as f32;
    let k = ki as u64;
    let h = |kk: u64| {
        mix(seed
            ^ i.wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ j.wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ kk.wrapping_mul(0x1656_67b1_9e37_79f9))
    };
    let (h0, h1) = (h(k), h(k.wrapping_add(1)));
    let re = uniform_pm1(h0) * (1.0 - t) + uniform_pm1(h1) * t;
    let im = uniform_pm1(mix(h0)) * (1.0 - t) + uniform_pm1(mix(h1)) * t;
    // Keep the variance independent of t.
    let norm = 1.0 / ((1.0 - t) * (1.0 - t) + t * t).sqrt();
    (re * norm, im * norm)
}

/// Gaussian taps (energy-normalised, Σw² = 1) of σ samples, half-width 2.5σ.
fn taps(sigma: f64) -> Vec<f32> {
    let sigma = sigma.max(0.3);
    let n = (2.5 * sigma).ceil() as i64;
    let w: Vec<f64> = (-n..=n).map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let e = w.iter().map(|v| v * v).sum::<f64>().sqrt();
    w.iter().map(|v| (v / e) as f32).collect()
}

/// Simulates one frame at `world_from_probe` (translation in mm). `seed` fixes the tissue's
/// scatterers (the same for every frame of a patient); `frame_seed` the receiver noise.
pub fn simulate(
    medium: &dyn Medium,
    world_from_probe: &Pose,
    probe: &ConvexProbe,
    chain: &Chain,
    seed: u64,
    frame_seed: u64,
) -> PolarFrame {
    let (nl, ns) = (probe.lines, probe.samples());
    let f = probe.frequency;
    let mut re = vec![0f32; nl * ns];
    let mut im = vec![0f32; nl * ns];
    let mut inside = vec![false; nl * ns];
    let clutter = 10f64.powf(chain.clutter_db / 20.0);
    let r0 = world_from_probe.rotation;
    // The elevation axis: the world axis closest to the probe's x.
    let ex = r0.col(0);
    let elev_axis = (0..3).max_by(|a, b| ex[*a].abs().total_cmp(&ex[*b].abs())).unwrap_or(1);
    let fine = probe.axial_step.min(0.15);
    for l in 0..nl {
        let phi = probe.line_angle(l);
        let dir_p = [0.0, phi.sin(), phi.cos()];
        let dir = r0.apply(dir_p);
        let start_p = [0.0, probe.radius * phi.sin(), probe.radius * phi.cos() - probe.radius];
        let mut p = world_from_probe.transform_point(start_p);
        let step = [0, 1, 2].map(|a| dir[a] * probe.axial_step);
        let mut prev = tissue::GEL;
        let mut tx = 1.0f64; // round-trip amplitude transmission through interfaces
        let mut att = 1.0f64; // round-trip attenuation
        let mut att0 = 1.0f64; // the nominal soft-tissue attenuation (for clutter)
        let mut in_patient = false;
        let a0 = (-2.0 * nepers_per_mm(chain.tgc, f) * probe.axial_step).exp();
        let step_att = PROPS.map(|pr| (-2.0 * nepers_per_mm(pr.attenuation, f) * probe.axial_step).exp());
        for s in 0..ns {
            p = [p[0] + step[0], p[1] + step[1], p[2] + step[2]];
            let (t, texture) = medium.label(p);
            let n = l * ns + s;
            if t != tissue::GEL {
                in_patient = true;
            }
            if !in_patient {
                continue; // nothing in the gel above the skin
            }
            inside[n] = true;
            let pr = &PROPS[t as usize];
            if t != prev {
                let z1 = PROPS[prev as usize].impedance;
                let rc = reflection(z1, pr.impedance);
                let theta = medium.normal(p, t).map(|nv| (-dot(nv, dir)).clamp(-1.0, 1.0).acos()).unwrap_or(0.0);
                let amp = chain.specular_gain * rc.abs() * incidence_factor(theta, pr.specular) * tx * att;
                re[n] += amp as f32;
                tx *= 1.0 - rc * rc;
                prev = t;
            }
            att *= step_att[t as usize];
            att0 *= a0;
            let (sr, si) = scatterer(seed, p, elev_axis, fine, probe.elevation);
            let (cr, ci) = scatterer(seed ^ 0x0c10_77e5, p, elev_axis, fine * 1.7, probe.elevation);
            let amp = ((pr.scatter * texture as f64).sqrt() * tx * att) as f32;
            let camp = (clutter * pr.scatter.max(0.3).sqrt() * att0) as f32;
            re[n] += amp * sr + camp * cr;
            im[n] += amp * si + camp * ci;
        }
    }
    // Axial PSF.
    let ka = taps(probe.axial_sigma / probe.axial_step);
    let half = (ka.len() / 2) as i64;
    let conv_axial = |src: &[f32]| {
        let mut out = vec![0f32; src.len()];
        for l in 0..nl {
            let row = &src[l * ns..(l + 1) * ns];
            let o = &mut out[l * ns..(l + 1) * ns];
            for s in 0..ns as i64 {
                let mut acc = 0f32;
                for (k, w) in ka.iter().enumerate() {
                    let q = s + k as i64 - half;
                    if (0..ns as i64).contains(&q) {
                        acc += w * row[q as usize];
                    }
                }
                o[s as usize] = acc;
            }
        }
        out
    };
    let (re, im) = (conv_axial(&re), conv_axial(&im));
    // Lateral PSF: σ grows away from the focus; in lines, it shrinks as the lines fan out.
    let dtheta = 2.0 * probe.half_angle_deg.to_radians() / nl as f64;
    let noise = 10f64.powf(chain.noise_db / 20.0) as f32;
    let mut envelope = vec![0f32; nl * ns];
    let g_tgc = 2.0 * nepers_per_mm(chain.tgc, f);
    let gain = 10f64.powf(chain.gain_db / 20.0);
    for s in 0..ns {
        let depth = (s as f64 + 1.0) * probe.axial_step;
        let sig_mm = probe.lateral_sigma * (1.0 + ((depth - probe.focus) / probe.rayleigh).powi(2)).sqrt();
        let kl = taps(sig_mm / ((probe.radius + depth) * dtheta));
        let hl = (kl.len() / 2) as i64;
        let tgc = if chain.apply_tgc { (g_tgc * depth).exp() * gain } else { gain } as f32;
        for l in 0..nl as i64 {
            let (mut ar, mut ai) = (0f32, 0f32);
            for (k, w) in kl.iter().enumerate() {
                let q = l + k as i64 - hl;
                if (0..nl as i64).contains(&q) {
                    let n = q as usize * ns + s;
                    ar += w * re[n];
                    ai += w * im[n];
                }
            }
            let n = l as usize * ns + s;
            if !inside[n] {
                continue;
            }
            let h = mix(frame_seed ^ (n as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            ar += noise * uniform_pm1(h);
            ai += noise * uniform_pm1(mix(h));
            envelope[n] = (ar * ar + ai * ai).sqrt() * tgc;
        }
    }
    PolarFrame { lines: nl, samples: ns, envelope, inside }
}

/// Log compression to 8 bits: 0 dB = the mean envelope of unit-scatter tissue (after TGC) plus
/// `headroom_db`; below −DR black; a power-law grey map.
pub fn grey(env: f32, chain: &Chain) -> u8 {
    // Unit tissue's rms envelope is √(2/3) (uniform complex scatterers, Σw² = 1 taps).
    const HEADROOM_DB: f64 = 18.0;
    let reference = (2.0f64 / 3.0).sqrt() * 10f64.powf(HEADROOM_DB / 20.0);
    let db = 20.0 * (env.max(1e-12) as f64 / reference).log10();
    let x = ((db + chain.dynamic_range_db) / chain.dynamic_range_db).clamp(0.0, 1.0);
    (255.0 * x.powf(chain.gamma)).round() as u8
}

/// Scan conversion's per-pixel lookup, the same for every frame of a probe and image size:
/// for each sector pixel, its four beam samples and weights.
#[derive(Debug, Clone)]
pub struct ScanTable {
    pub width: usize,
    pub height: usize,
    /// (pixel, line 0, sample 0, line weight, sample weight) for the pixels in the sector.
    entries: Vec<(u32, u32, u32, f32, f32)>,
    pub mask: Vec<bool>,
    lines: usize,
    samples: usize,
}

impl ScanTable {
    /// Pixels of `pixel` mm on the probe's y–z plane: column centre = the probe axis, row 0 =
    /// the face centre.
    pub fn new(probe: &ConvexProbe, width: usize, height: usize, pixel: f64) -> ScanTable {
        let ha = probe.half_angle_deg.to_radians();
        let (nl, ns) = (probe.lines, probe.samples());
        let dth = 2.0 * ha / nl as f64;
        let c0 = (width as f64 - 1.0) / 2.0;
        let mut entries = vec![];
        let mut mask = vec![false; width * height];
        for r in 0..height {
            for c in 0..width {
                let (y, z) = ((c as f64 - c0) * pixel, r as f64 * pixel + probe.radius);
                let depth = (y * y + z * z).sqrt() - probe.radius;
                let phi = y.atan2(z);
                if phi.abs() > ha || !(0.0..=probe.depth).contains(&depth) {
                    continue;
                }
                let n = r * width + c;
                mask[n] = true;
                let fl = ((phi + ha) / dth - 0.5).clamp(0.0, nl as f64 - 1.0);
                let fs = (depth / probe.axial_step - 1.0).clamp(0.0, ns as f64 - 1.0);
                let (l0, s0) = (fl as usize, fs as usize);
                entries.push((n as u32, l0 as u32, s0 as u32, (fl - l0 as f64) as f32, (fs - s0 as f64) as f32));
            }
        }
        ScanTable { width, height, entries, mask, lines: nl, samples: ns }
    }

    /// The 8-bit image of a frame; pixels outside the sector or above the skin are 0.
    pub fn convert(&self, frame: &PolarFrame, chain: &Chain) -> Vec<u8> {
        assert_eq!((frame.lines, frame.samples), (self.lines, self.samples), "frame and table of one probe");
        let (nl, ns) = (self.lines, self.samples);
        let mut img = vec![0u8; self.width * self.height];
        for &(n, l0, s0, tl, ts) in &self.entries {
            let (l0, s0) = (l0 as usize, s0 as usize);
            let (l1, s1) = ((l0 + 1).min(nl - 1), (s0 + 1).min(ns - 1));
            if !(frame.inside[l0 * ns + s0] && frame.inside[l1 * ns + s1]) {
                continue;
            }
            let at = |l: usize, s: usize| frame.envelope[l * ns + s];
            let e = (1.0 - tl) * ((1.0 - ts) * at(l0, s0) + ts * at(l0, s1))
                + tl * ((1.0 - ts) * at(l1, s0) + ts * at(l1, s1));
            img[n as usize] = grey(e, chain);
        }
        img
    }
}

/// Scan conversion of one frame (see [`ScanTable`]): the image and the sector mask.
pub fn scan_convert(
    frame: &PolarFrame,
    probe: &ConvexProbe,
    chain: &Chain,
    width: usize,
    height: usize,
    pixel: f64,
) -> (Vec<u8>, Vec<bool>) {
    let t = ScanTable::new(probe, width, height, pixel);
    (t.convert(frame, chain), t.mask)
}

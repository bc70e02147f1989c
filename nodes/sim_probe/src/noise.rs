//! Seeded, deterministic noise: a 64-bit mixing hash and smooth 3-D value noise.

/// SplitMix64's finaliser: a good 64-bit mix.
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform value in [0, 1) for a lattice point.
#[inline]
fn lattice(seed: u64, i: i32, j: i32, k: i32) -> f32 {
    let h = mix(seed
        ^ (i as u32 as u64)
        ^ ((j as u32 as u64) << 21)
        ^ ((k as u32 as u64) << 42)
        ^ ((k as u32 as u64) >> 22));
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Value noise in [0, 1] at (x, y, z) in lattice units (smoothstep-interpolated).
#[inline]
pub fn value3(seed: u64, x: f32, y: f32, z: f32) -> f32 {
    let (fx, fy, fz) = (x.floor(), y.floor(), z.floor());
    let (i, j, k) = (fx as i32, fy as i32, fz as i32);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (tx, ty, tz) = (s(x - fx), s(y - fy), s(z - fz));
    let l = |a, b, c| lattice(seed, i + a, j + b, k + c);
    let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
    let x00 = lerp(l(0, 0, 0), l(1, 0, 0), tx);
    let x10 = lerp(l(0, 1, 0), l(1, 1, 0), tx);
    let x01 = lerp(l(0, 0, 1), l(1, 0, 1), tx);
    let x11 = lerp(l(0, 1, 1), l(1, 1, 1), tx);
    lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz)
}

/// A small deterministic generator for parameters (not for the per-voxel noise).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(mix(seed ^ 0x005e_ed0f_500a_u64))
    }
    /// The generator's whole state (for checkpoints: [`Rng::from_state`] continues the stream).
    pub fn state(&self) -> u64 {
        self.0
    }
    pub fn from_state(state: u64) -> Rng {
        Rng(state)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

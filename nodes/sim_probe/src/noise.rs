//! Seeded, deterministic noise: a 64-bit mixing hash and smooth 3-D value noise.

pub use scan_model::rng::{Rng, mix};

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

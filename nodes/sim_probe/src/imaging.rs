//! The imaging model: a `width × height` image on the probe's y–z plane. Pixel (r, c) lies at
//! probe coordinates (0, (c − (W−1)/2)·pixel, r·pixel): row = depth along +z from the
//! transducer face, column = lateral along +y. Values are trilinear samples of the volume,
//! zero outside it; an optional convex (fan) mask zeroes pixels outside the probe's sector.

use crate::geom::Pose;
use crate::volume::Volume;
use serde::{Deserialize, Serialize};

/// A convex probe's field of view: a sector of `half_angle_deg` whose apex lies `radius_m`
/// above the transducer face centre (the array's radius of curvature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fan {
    pub radius_m: f64,
    pub half_angle_deg: f64,
}

/// Image size and pixel pitch (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ImagingParams {
    pub width: usize,
    pub height: usize,
    pub pixel_m: f64,
    pub fan: Option<Fan>,
}

impl Default for ImagingParams {
    fn default() -> Self {
        ImagingParams { width: 150, height: 150, pixel_m: 0.0005, fan: None }
    }
}

impl ImagingParams {
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 4096 || self.height > 4096 {
            return Err(format!("image size {}×{} must be 1…4096", self.width, self.height));
        }
        if !(self.pixel_m.is_finite() && self.pixel_m > 0.0) {
            return Err(format!("pixel size {} m must be positive", self.pixel_m));
        }
        if let Some(f) = self.fan
            && !(f.radius_m > 0.0 && f.half_angle_deg > 0.0 && f.half_angle_deg < 90.0)
        {
            return Err(format!("fan {f:?}: radius must be > 0 and half angle in (0, 90)°"));
        }
        Ok(())
    }

    /// Probe-frame position (metres) of pixel (r, c).
    pub fn pixel_position(&self, r: usize, c: usize) -> [f64; 3] {
        [0.0, (c as f64 - (self.width as f64 - 1.0) / 2.0) * self.pixel_m, r as f64 * self.pixel_m]
    }

    /// The fan mask (true = inside the sector), or None without a fan.
    pub fn mask(&self) -> Option<Vec<bool>> {
        let f = self.fan?;
        let tan = f.half_angle_deg.to_radians().tan();
        let mut m = Vec::with_capacity(self.width * self.height);
        for r in 0..self.height {
            for c in 0..self.width {
                let [_, y, z] = self.pixel_position(r, c);
                let za = z + f.radius_m;
                m.push((y * y + za * za).sqrt() >= f.radius_m && y.abs() <= za * tan);
            }
        }
        Some(m)
    }
}

/// A volume prepared for fast slicing: 8-bit voxels with a one-voxel zero border, so the
/// inner loop needs no per-neighbour bounds tests.
#[derive(Debug, Clone)]
pub struct Slicer {
    padded: Vec<u8>,
    /// Padded dims.
    n: [usize; 3],
    /// index = rows of `index_from_world` (voxel per mm) and the offset, for the padded grid.
    index_rows: [[f64; 3]; 3],
    index_offset: [f64; 3],
}

impl Slicer {
    pub fn new(volume: &Volume) -> Slicer {
        let v8 = volume.to_u8();
        let [nx, ny, nz] = volume.dims;
        let n = [nx + 2, ny + 2, nz + 2];
        let mut padded = vec![0u8; n[0] * n[1] * n[2]];
        for k in 0..nz {
            for j in 0..ny {
                let src = &v8[nx * (j + ny * k)..][..nx];
                let dst = 1 + n[0] * ((j + 1) + n[1] * (k + 1));
                padded[dst..dst + nx].copy_from_slice(src);
            }
        }
        // padded index = A·(p_mm − origin) + 1, A rows = axis / spacing.
        let mut rows = [[0.0; 3]; 3];
        for a in 0..3 {
            for d in 0..3 {
                rows[a][d] = volume.axes[a][d] / volume.spacing[a];
            }
        }
        let offset = [0, 1, 2].map(|a| 1.0 - crate::geom::dot(rows[a], volume.origin));
        Slicer { padded, n, index_rows: rows, index_offset: offset }
    }

    /// Padded continuous index of a world point in metres.
    fn padded_index(&self, p_m: [f64; 3]) -> [f64; 3] {
        let p = crate::geom::scale(p_m, 1000.0);
        [0, 1, 2].map(|a| crate::geom::dot(self.index_rows[a], p) + self.index_offset[a])
    }

    /// Slices the image at `world_from_probe` into `out` (row-major, `width` per row).
    pub fn slice_into(&self, world_from_probe: &Pose, params: &ImagingParams, out: &mut [u8]) {
        let (w, h) = (params.width, params.height);
        assert_eq!(out.len(), w * h, "output buffer must hold width × height pixels");
        let origin = self.padded_index(world_from_probe.transform_point(params.pixel_position(0, 0)));
        let along_c = self.padded_index(world_from_probe.transform_point(params.pixel_position(0, 1)));
        let along_r = self.padded_index(world_from_probe.transform_point(params.pixel_position(1, 0)));
        let dc = [0, 1, 2].map(|a| along_c[a] - origin[a]);
        let dr = [0, 1, 2].map(|a| along_r[a] - origin[a]);
        let (sy, sz) = (self.n[0], self.n[0] * self.n[1]);
        let lim = [0, 1, 2].map(|a| (self.n[a] - 1) as f64);
        for (r, row) in out.chunks_exact_mut(w).enumerate() {
            let s = [0, 1, 2].map(|a| origin[a] + r as f64 * dr[a]);
            let (c0, c1) = inside_range(s, dc, lim, w);
            row[..c0].fill(0);
            row[c1..].fill(0);
            if c0 >= c1 {
                continue;
            }
            let (sx, sy_, sz_) = (s[0] as f32, s[1] as f32, s[2] as f32);
            let (dx, dy, dz) = (dc[0] as f32, dc[1] as f32, dc[2] as f32);
            let vol = &self.padded[..];
            for (c, px) in row.iter_mut().enumerate().take(c1).skip(c0) {
                let cf = c as f32;
                let x = sx + cf * dx;
                let y = sy_ + cf * dy;
                let z = sz_ + cf * dz;
                let (ix, iy, iz) = (x as usize, y as usize, z as usize);
                let (fx, fy, fz) = (x - ix as f32, y - iy as f32, z - iz as f32);
                let i = ix + iy * sy + iz * sz;
                let l = |o: usize| vol[i + o] as f32;
                let c00 = l(0) + fx * (l(1) - l(0));
                let c10 = l(sy) + fx * (l(sy + 1) - l(sy));
                let c01 = l(sz) + fx * (l(sz + 1) - l(sz));
                let c11 = l(sz + sy) + fx * (l(sz + sy + 1) - l(sz + sy));
                let c0_ = c00 + fy * (c10 - c00);
                let c1_ = c01 + fy * (c11 - c01);
                *px = (c0_ + fz * (c1_ - c0_) + 0.5) as u8;
            }
        }
        if let Some(mask) = params.mask() {
            for (p, m) in out.iter_mut().zip(mask) {
                if !m {
                    *p = 0;
                }
            }
        }
    }

    pub fn slice(&self, world_from_probe: &Pose, params: &ImagingParams) -> Vec<u8> {
        let mut out = vec![0; params.width * params.height];
        self.slice_into(world_from_probe, params, &mut out);
        out
    }
}

/// Columns c in [c0, c1) whose samples s + c·d lie in [0, lim) on every axis, with a margin
/// so that floor + 1 stays inside the padded grid.
fn inside_range(s: [f64; 3], d: [f64; 3], lim: [f64; 3], w: usize) -> (usize, usize) {
    const EPS: f64 = 1e-4;
    let (mut lo, mut hi) = (0.0f64, w as f64);
    for a in 0..3 {
        let (a0, a1) = (EPS, lim[a] - EPS);
        if d[a].abs() < 1e-12 {
            if !(s[a] >= a0 && s[a] <= a1) {
                return (0, 0);
            }
            continue;
        }
        let (t0, t1) = ((a0 - s[a]) / d[a], (a1 - s[a]) / d[a]);
        let (t0, t1) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
        lo = lo.max(t0.ceil());
        hi = hi.min(t1.floor() + 1.0);
    }
    if hi <= lo {
        return (0, 0);
    }
    (lo.max(0.0) as usize, (hi.min(w as f64)) as usize)
}

/// The straightforward per-pixel implementation (the benchmark's baseline and the tests'
/// reference): each pixel transformed, located and interpolated on its own, in f64.
pub fn slice_reference(volume: &Volume, world_from_probe: &Pose, params: &ImagingParams) -> Vec<u8> {
    let v8 = volume.to_u8();
    let [nx, ny, nz] = volume.dims;
    let at = |i: i64, j: i64, k: i64| -> f64 {
        if i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64 {
            0.0
        } else {
            v8[i as usize + nx * (j as usize + ny * k as usize)] as f64
        }
    };
    let mask = params.mask();
    let mut out = vec![0u8; params.width * params.height];
    for r in 0..params.height {
        for c in 0..params.width {
            if mask.as_ref().is_some_and(|m| !m[r * params.width + c]) {
                continue;
            }
            let p = crate::geom::scale(world_from_probe.transform_point(params.pixel_position(r, c)), 1000.0);
            let [x, y, z] = volume.index_from_world(p);
            let (i, j, k) = (x.floor(), y.floor(), z.floor());
            let (fx, fy, fz) = (x - i, y - j, z - k);
            let (i, j, k) = (i as i64, j as i64, k as i64);
            let mut v = 0.0;
            for (dk, wz) in [(0, 1.0 - fz), (1, fz)] {
                for (dj, wy) in [(0, 1.0 - fy), (1, fy)] {
                    for (di, wx) in [(0, 1.0 - fx), (1, fx)] {
                        v += wx * wy * wz * at(i + di, j + dj, k + dk);
                    }
                }
            }
            out[r * params.width + c] = (v + 0.5).clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// Fraction of non-zero pixels (the RL environment's "still on the patient" test).
pub fn nonzero_fraction(img: &[u8]) -> f64 {
    img.iter().filter(|&&v| v != 0).count() as f64 / img.len().max(1) as f64
}

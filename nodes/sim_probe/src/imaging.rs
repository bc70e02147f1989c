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
        ImagingParams {
            width: scan_model::image::SIZE,
            height: scan_model::image::SIZE,
            pixel_m: scan_model::image::PIXEL_M,
            fan: None,
        }
    }
}

impl ImagingParams {
    pub fn validate(&self) -> Result<(), crate::SimError> {
        if self.width == 0 || self.height == 0 || self.width > 4096 || self.height > 4096 {
            return Err(crate::SimError::Invalid(format!("image size {}×{} must be 1…4096", self.width, self.height)));
        }
        if !(self.pixel_m.is_finite() && self.pixel_m > 0.0) {
            return Err(crate::SimError::Invalid(format!("pixel size {} m must be positive", self.pixel_m)));
        }
        if let Some(f) = self.fan
            && !(f.radius_m > 0.0 && f.half_angle_deg > 0.0 && f.half_angle_deg < 90.0)
        {
            return Err(crate::SimError::Invalid(format!("fan {f:?}: radius must be > 0 and half angle in (0, 90)°")));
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

/// Voxels per brick edge; bricks overlap by one voxel so a sample's 2×2×2 neighbourhood
/// always lies inside one brick.
const B: usize = 4;
/// Bytes per stored brick: (B + 1)³ = 125, padded to two cache lines.
const BRICK_BYTES: usize = 128;
/// In-brick strides of y and z.
const BY: usize = B + 1;
const BZ: usize = (B + 1) * (B + 1);

/// A volume prepared for fast slicing: 8-bit voxels with a one-voxel zero border, in the
/// layout the row kernel in use reads.
#[derive(Debug, Clone)]
pub struct Slicer {
    data: Layout,
    /// Padded dims (voxels).
    n: [usize; 3],
    /// index = rows of `index_from_world` (voxel per mm) and the offset, for the padded grid.
    index_rows: [[f64; 3]; 3],
    index_offset: [f64; 3],
    /// The vector path in use (the scalar loop finishes what it leaves).
    path: Path,
}

/// Which row kernel samples the pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    Scalar,
    /// 8 pixels per step on bricks, four 32-bit gathers of x-neighbour pairs (volumes too
    /// large for the cell layout).
    Avx2,
    /// The AVX-512 kernel's arithmetic on 8-lane AVX2 registers, on cells: one 8-byte load
    /// per pixel, and the same bytes as [`Path::Avx512`].
    Avx2Cells,
    /// 16 pixels per step on cells, one 64-bit gather per pixel fetches all eight neighbours.
    Avx512,
}

#[derive(Debug, Clone)]
enum Layout {
    /// Overlapping 4×4×4 bricks (125 bytes each, two cache lines): an oblique plane touches
    /// few cache lines and the eight neighbours of a sample sit at fixed offsets.
    Bricks { bytes: Vec<u8>, nb: [usize; 3] },
    /// One 32-bit cell per padded voxel (x, y, z), z fastest: the bytes of voxels (x, y),
    /// (x+1, y), (x, y+1), (x+1, y+1) at that z. Cells z and z + 1 are adjacent, so one 8-byte
    /// read gives a sample's whole 2×2×2 neighbourhood (4 bytes per voxel). The probe looks
    /// down, so an image column runs along z through one cache line per 16 rows.
    Cells(Vec<u32>),
}

impl Slicer {
    pub fn new(volume: &Volume) -> Slicer {
        let v8 = volume.to_u8();
        let [nx, ny, nz] = volume.dims;
        let n = [nx + 2, ny + 2, nz + 2];
        // Padded voxel (i, j, k) = original (i − 1, j − 1, k − 1), zero outside.
        let at = |i: usize, j: usize, k: usize| -> u8 {
            if i == 0 || j == 0 || k == 0 || i > nx || j > ny || k > nz {
                0
            } else {
                v8[(i - 1) + nx * ((j - 1) + ny * (k - 1))]
            }
        };
        // padded index = A·(p_mm − origin) + 1, A rows = axis / spacing.
        let rows = [0, 1, 2].map(|a| crate::geom::scale(volume.axes[a], 1.0 / volume.spacing[a]));
        let offset = [0, 1, 2].map(|a| 1.0 - crate::geom::dot(rows[a], volume.origin));
        let (path, data) = if cells_fit(n) && simd::avx512_available() {
            (Path::Avx512, Layout::Cells(cells(n, at)))
        } else if cells_fit(n) && simd::available() {
            (Path::Avx2Cells, Layout::Cells(cells(n, at)))
        } else {
            let (bytes, nb) = bricks(n, at);
            let path = if bytes.len() < i32::MAX as usize && simd::available() { Path::Avx2 } else { Path::Scalar };
            (path, Layout::Bricks { bytes, nb })
        };
        Slicer { data, n, index_rows: rows, index_offset: offset, path }
    }

    /// Forces the portable scalar path (for comparison and tests).
    pub fn without_simd(mut self) -> Slicer {
        self.path = Path::Scalar;
        self
    }

    /// Uses at most AVX2 (for comparison and tests): the 8-lane kernel on the same cells.
    pub fn without_avx512(mut self) -> Slicer {
        if self.path == Path::Avx512 {
            self.path = if simd::available() { Path::Avx2Cells } else { Path::Scalar };
        }
        self
    }

    /// The bricked layout and its AVX2 kernel (for comparison and tests).
    pub fn bricked(mut self) -> Slicer {
        if let Layout::Cells(c) = &self.data {
            let n = self.n;
            let (bytes, nb) = bricks(n, |i, j, k| c[k + n[2] * (i + n[0] * j)] as u8);
            self.data = Layout::Bricks { bytes, nb };
            if self.path != Path::Scalar {
                self.path = if bytes_fit(&self.data) && simd::available() { Path::Avx2 } else { Path::Scalar };
            }
        }
        self
    }

    /// Whether a vector path is in use.
    pub fn uses_simd(&self) -> bool {
        self.path != Path::Scalar
    }

    /// The row kernel in use.
    pub fn path(&self) -> Path {
        self.path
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
        let lim = [0, 1, 2].map(|a| (self.n[a] - 1) as f64);
        let inv = dc.map(|v| if v.abs() < 1e-12 { 0.0 } else { 1.0 / v });
        let d = dc.map(|v| v as f32);
        let kernel = match self.path {
            Path::Avx512 => simd::Row16::new(d, self.n).map(simd::CellKernel::K16),
            Path::Avx2Cells => simd::Row8::new(d, self.n).map(simd::CellKernel::K8),
            _ => None,
        };
        // Software prefetch into L2 of the row AHEAD further down, every `every`-th row (and,
        // from row 0, the rows before it): a tilted plane crosses a new cell column every row
        // or two, and the hardware prefetchers cannot follow 150 interleaved columns. A pixel
        // column enters a new cache line (16 cells along z) every 16 rows of z travel and at
        // every x or y cell border, so near-upright planes prefetch every 6th or 8th row,
        // the others every 4th. Tuned on `sononav bench slice` (BENCHMARKS.md): random poses
        // with cold caches ~17 k → ~20 k slices/s; the adaptive interval added 2–7 % to every
        // pose set.
        const AHEAD: usize = 24;
        let lines_per_row = dr[0].abs() + dr[1].abs() + dr[2].abs() / 16.0;
        let every = [8, 6].into_iter().find(|&e| e as f64 * lines_per_row <= 1.0).unwrap_or(4);
        // Each row's start and inside columns, once (the prefetch looks at rows ahead).
        let rows: Vec<([f64; 3], (usize, usize))> = (0..h)
            .map(|r| {
                let s = [0, 1, 2].map(|a| origin[a] + r as f64 * dr[a]);
                (s, inside_range(s, dc, inv, lim, w))
            })
            .collect();
        for (r, row) in out.chunks_exact_mut(w).enumerate() {
            if let (Some(k), Layout::Cells(cells)) = (&kernel, &self.data) {
                let first = if r == 0 { every } else { AHEAD };
                if r % every == 0 {
                    for &(sa, (a0, a1)) in rows.iter().take(r + AHEAD + 1).skip(r + first).step_by(every) {
                        k.prefetch(cells, sa.map(|v| v as f32), a0, a1);
                    }
                }
            }
            let (s, (c0, c1)) = rows[r];
            row[..c0].fill(0);
            row[c1..].fill(0);
            if c0 >= c1 {
                continue;
            }
            let s = s.map(|v| v as f32);
            let (c0, corners): (usize, &dyn Fn(usize, usize, usize) -> [f32; 8]) = match &self.data {
                Layout::Bricks { bytes, nb } => {
                    let c0 = if self.path == Path::Scalar {
                        c0
                    } else {
                        simd::row(bytes, s, d, [nb[0], nb[1]], c0, c1, row)
                    };
                    (c0, &move |ix, iy, iz| {
                        let brick = (ix / B) + nb[0] * ((iy / B) + nb[1] * (iz / B));
                        let i = brick * BRICK_BYTES + (ix % B) + BY * (iy % B) + BZ * (iz % B);
                        [0, 1, BY, BY + 1, BZ, BZ + 1, BZ + BY, BZ + BY + 1].map(|o| bytes[i + o] as f32)
                    })
                }
                Layout::Cells(cells) => {
                    let n = self.n;
                    let c0 = match &kernel {
                        Some(k) => k.row(cells, s, c0, c1, row),
                        None => c0,
                    };
                    (c0, &move |ix, iy, iz| {
                        let i = iz + n[2] * (ix + n[0] * iy);
                        let q = cells[i] as u64 | (cells[i + 1] as u64) << 32;
                        std::array::from_fn(|k| (q >> (8 * k)) as u8 as f32)
                    })
                }
            };
            // The scalar path, and the columns the vector kernels leave.
            for (c, px) in row.iter_mut().enumerate().take(c1).skip(c0) {
                let cf = c as f32;
                let (x, y, z) = (s[0] + cf * d[0], s[1] + cf * d[1], s[2] + cf * d[2]);
                let (ix, iy, iz) = (x as usize, y as usize, z as usize);
                let (fx, fy, fz) = (x - ix as f32, y - iy as f32, z - iz as f32);
                // Corners in the order (x, y, z) = 000, 100, 010, 110, 001, 101, 011, 111.
                let l = corners(ix, iy, iz);
                let c00 = l[0] + fx * (l[1] - l[0]);
                let c10 = l[2] + fx * (l[3] - l[2]);
                let c01 = l[4] + fx * (l[5] - l[4]);
                let c11 = l[6] + fx * (l[7] - l[6]);
                let a = c00 + fy * (c10 - c00);
                let b = c01 + fy * (c11 - c01);
                *px = (a + fz * (b - a) + 0.5) as u8;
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

/// Asks Linux to back a large, still untouched buffer with 2 MiB pages: a slice reads
/// scattered cells over the whole volume, and with 4 KiB pages most of those reads would
/// also miss the TLB. Advisory only; nothing changes where it is refused.
fn huge_pages<T>(buf: &mut [T]) {
    #[cfg(target_os = "linux")]
    #[allow(unsafe_code)]
    {
        const HUGE: usize = 2 << 20;
        let (start, len) = (buf.as_mut_ptr() as usize, std::mem::size_of_val(buf));
        let first = start.div_ceil(HUGE) * HUGE;
        let end = (start + len) / HUGE * HUGE;
        if end > first {
            // SAFETY: the range lies inside `buf`, which we own; MADV_HUGEPAGE changes only
            // how the kernel backs those pages, never their contents.
            unsafe { libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE) };
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buf;
}

/// Whether padded dims `n` suit the cell kernels' index arithmetic: x and y packed in
/// 16-bit halves, cell indices in i32.
fn cells_fit(n: [usize; 3]) -> bool {
    n[0] < i16::MAX as usize && n[1] < i16::MAX as usize && n[0] * n[1] * n[2] < i32::MAX as usize
}

fn bytes_fit(data: &Layout) -> bool {
    matches!(data, Layout::Bricks { bytes, .. } if bytes.len() < i32::MAX as usize)
}

/// The bricked layout of padded dims `n` (see [`Layout::Bricks`]).
fn bricks(n: [usize; 3], at: impl Fn(usize, usize, usize) -> u8) -> (Vec<u8>, [usize; 3]) {
    let nb = [0, 1, 2].map(|a| (n[a] - 1).div_ceil(B));
    // 4 trailing bytes: the AVX2 path reads 32-bit words at byte offsets.
    let mut bytes = vec![0u8; nb[0] * nb[1] * nb[2] * BRICK_BYTES + 4];
    for bz in 0..nb[2] {
        for by in 0..nb[1] {
            for bx in 0..nb[0] {
                let base = (bx + nb[0] * (by + nb[1] * bz)) * BRICK_BYTES;
                for lz in 0..=B {
                    for ly in 0..=B {
                        for lx in 0..=B {
                            let (i, j, k) = (B * bx + lx, B * by + ly, B * bz + lz);
                            if i < n[0] && j < n[1] && k < n[2] {
                                bytes[base + lx + BY * ly + BZ * lz] = at(i, j, k);
                            }
                        }
                    }
                }
            }
        }
    }
    (bytes, nb)
}

/// The cell layout of padded dims `n` (see [`Layout::Cells`]), one spare cell at the end.
fn cells(n: [usize; 3], at: impl Fn(usize, usize, usize) -> u8) -> Vec<u32> {
    let mut c = vec![0u32; n[0] * n[1] * n[2] + 1];
    huge_pages(&mut c);
    let get = |i: usize, j: usize, k: usize| if i < n[0] && j < n[1] { at(i, j, k) as u32 } else { 0 };
    for j in 0..n[1] {
        for i in 0..n[0] {
            let col = n[2] * (i + n[0] * j);
            for k in 0..n[2] {
                c[col + k] = get(i, j, k) | get(i + 1, j, k) << 8 | get(i, j + 1, k) << 16 | get(i + 1, j + 1, k) << 24;
            }
        }
    }
    c
}

/// The vector paths: AVX2 on bricks (8 pixels at a time, each x-neighbour pair fetched by one
/// 32-bit gather), and on cells AVX-512 ([`simd::Row16`]) or the same arithmetic in AVX2
/// ([`simd::Row8`]).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod simd {
    use super::{B, BRICK_BYTES, BY, BZ};
    use std::arch::x86_64::*;

    pub fn available() -> bool {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }

    pub fn avx512_available() -> bool {
        std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512dq")
    }

    /// The AVX-512 row kernel on the cell layout, set up once per slice (direction `d` along
    /// a row, padded dims `n`).
    #[derive(Clone, Copy)]
    pub struct Row16 {
        xy_mul: __m512i,
        nz: __m512i,
        d: [__m512; 3],
        step: [__m512; 3],
        n: [usize; 3],
    }

    impl Row16 {
        /// None without AVX-512 (F, BW, DQ) or when `n` does not fit its index arithmetic
        /// (x and y below 2¹⁵, cells indexable by i32).
        pub fn new(d: [f32; 3], n: [usize; 3]) -> Option<Row16> {
            // SAFETY: the features were detected.
            (avx512_available() && super::cells_fit(n)).then(|| unsafe { Row16::setup(d, n) })
        }

        #[target_feature(enable = "avx512f,avx512bw,avx512dq")]
        unsafe fn setup(d: [f32; 3], n: [usize; 3]) -> Row16 {
            Row16 {
                // (x, y) packed in 16-bit halves, times (1, n_x), summed: x + n_x·y.
                xy_mul: _mm512_set1_epi32(1 | ((n[0] as i32) << 16)),
                nz: _mm512_set1_epi32(n[2] as i32),
                d: d.map(|v| _mm512_set1_ps(v)),
                step: d.map(|v| _mm512_set1_ps(16.0 * v)),
                n,
            }
        }

        /// Prefetches the cells of columns [c0, c1) (whole blocks of 16) of a later row into
        /// L2.
        pub fn prefetch(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize) {
            if c1 < c0 + 16 {
                return;
            }
            // SAFETY: `new` checked the features; a prefetch never faults, whatever the
            // address (the addresses are computed with wrapping arithmetic).
            unsafe { self.prefetch_avx512(cells, s, c0, c1) }
        }

        #[target_feature(enable = "avx512f,avx512bw,avx512dq")]
        unsafe fn prefetch_avx512(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize) {
            let base = cells.as_ptr() as *const i8;
            let lane =
                _mm512_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0);
            let s = s.map(|v| _mm512_set1_ps(v));
            let mut c = c0;
            while c + 16 <= c1 {
                let cf = _mm512_add_ps(_mm512_set1_ps(c as f32), lane);
                let [x, y, z] = [0, 1, 2].map(|a| _mm512_fmadd_ps(cf, self.d[a], s[a]));
                let (xi, yi, zi) = (_mm512_cvttps_epi32(x), _mm512_cvttps_epi32(y), _mm512_cvttps_epi32(z));
                let xy = _mm512_madd_epi16(_mm512_or_si512(xi, _mm512_slli_epi32::<16>(yi)), self.xy_mul);
                let idx = _mm512_add_epi32(_mm512_mullo_epi32(xy, self.nz), zi);
                let mut ib = [0u32; 16];
                // SAFETY: 64 bytes written into a 64-byte array.
                unsafe { _mm512_storeu_si512(ib.as_mut_ptr() as *mut _, idx) };
                for &i in &ib {
                    _mm_prefetch::<_MM_HINT_T1>(base.wrapping_add(4 * i as usize));
                }
                c += 16;
            }
        }

        /// Samples columns [c0, c1) of the row starting at padded index `s`, 16 at a time
        /// (when there are at least 16); returns where the scalar remainder starts. Callers
        /// pass only columns that `inside_range` accepted.
        pub fn row(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) -> usize {
            let n = self.n;
            assert!(c1 <= out.len() && cells.len() > n[0] * n[1] * n[2]);
            // SAFETY: `new` checked the features. Every cell index the kernel forms is
            // ⌊z⌋ + n_z·(⌊x⌋ + n_x·⌊y⌋) with 0 ≤ ⌊·⌋ ≤ n − 1 (accepted columns, truncation
            // towards zero), at most n_x·n_y·n_z − 1, so it and the cell after it lie inside
            // `cells`.
            unsafe { self.row_avx512(cells, s, c0, c1, out) }
        }

        #[target_feature(enable = "avx512f,avx512bw,avx512dq")]
        unsafe fn row_avx512(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) -> usize {
            if c1 < c0 + 16 {
                return c0;
            }
            let base = cells.as_ptr() as *const i64;
            let lane =
                _mm512_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0);
            let offset_half = _mm512_set1_ps(32768.0 - 0.5);
            let (xy_mul, nz, d, step) = (self.xy_mul, self.nz, self.d, self.step);
            let s = s.map(|v| _mm512_set1_ps(v));
            let at = |c: usize| {
                let cf = _mm512_add_ps(_mm512_set1_ps(c as f32), lane);
                [0, 1, 2].map(|a| _mm512_fmadd_ps(cf, d[a], s[a]))
            };
            // Block k covers columns [start(k), start(k) + 16); the last overlaps the one
            // before instead of leaving a scalar tail.
            let blocks = (c1 - c0).div_ceil(16);
            let start = |k: usize| (c0 + 16 * k).min(c1 - 16);
            // Stage 1: fractions and the gathers of the block at `pos`.
            let fetch = |[x, y, z]: [__m512; 3]| {
                // Coordinates are ≥ 0 here, so truncation is floor and the reduction
                // x − ⌊x⌋ is the fraction.
                let (xi, yi, zi) = (_mm512_cvttps_epi32(x), _mm512_cvttps_epi32(y), _mm512_cvttps_epi32(z));
                const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
                let f = [_mm512_reduce_ps::<FLOOR>(x), _mm512_reduce_ps::<FLOOR>(y), _mm512_reduce_ps::<FLOOR>(z)];
                let xy = _mm512_madd_epi16(_mm512_or_si512(xi, _mm512_slli_epi32::<16>(yi)), xy_mul);
                let idx = _mm512_add_epi32(_mm512_mullo_epi32(xy, nz), zi);
                let (lo, hi) = (_mm512_castsi512_si256(idx), _mm512_extracti64x4_epi64::<1>(idx));
                // SAFETY: see `row`: cells idx and idx + 1 lie inside `cells`.
                let g = unsafe { (_mm512_i32gather_epi64::<4>(lo, base), _mm512_i32gather_epi64::<4>(hi, base)) };
                (g, f)
            };
            // Stage 2: the trilinear blend of the fetched corners, as 16 bytes.
            let blend = |((g_lo, g_hi), [fx, fy, fz]): ((__m512i, __m512i), [__m512; 3])| {
                // Cells at z (the even dwords of the gathered qwords) and at z + 1 (the odd
                // ones), 16 pixels each: one dword permute per z instead of one byte permute
                // per corner, which keeps the shuffle port free.
                let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
                let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
                let (z0, z1) =
                    (_mm512_permutex2var_epi32(g_lo, even, g_hi), _mm512_permutex2var_epi32(g_lo, odd, g_hi));
                // Each corner becomes the f32 32768 + v: its byte moved to mantissa bits 8–15
                // and or-ed with 0x4700_0000 (32768.0) in one ternary-logic op. The lerps keep
                // the offset (their weights sum to 1), and at 32768 + 255 an f32 still
                // resolves 1/256 of a grey level.
                let (byte1, e) = (_mm512_set1_epi32(0xFF00), _mm512_set1_epi32(0x4700_0000));
                // (x & byte1) | e
                let f32_of = |x: __m512i| _mm512_castsi512_ps(_mm512_ternarylogic_epi32::<0xEA>(x, byte1, e));
                // Bytes 0–3 of a cell: (x, y), (x+1, y), (x, y+1), (x+1, y+1).
                let split = |c: __m512i| {
                    [
                        f32_of(_mm512_slli_epi32::<8>(c)),
                        f32_of(c),
                        f32_of(_mm512_srli_epi32::<8>(c)),
                        f32_of(_mm512_srli_epi32::<16>(c)),
                    ]
                };
                let (a, b) = (split(z0), split(z1));
                let corner = |k: usize| if k < 4 { a[k] } else { b[k - 4] };
                let lerp = |f: __m512, a: __m512, b: __m512| _mm512_fmadd_ps(f, _mm512_sub_ps(b, a), a);
                let c00 = lerp(fx, corner(0), corner(1));
                let c10 = lerp(fx, corner(2), corner(3));
                let c01 = lerp(fx, corner(4), corner(5));
                let c11 = lerp(fx, corner(6), corner(7));
                let v = lerp(fz, lerp(fy, c00, c10), lerp(fy, c01, c11));
                // 16 × i32 → 16 × u8 with unsigned saturation.
                _mm512_cvtusepi32_epi8(_mm512_cvttps_epi32(_mm512_sub_ps(v, offset_half)))
            };
            // Software-pipelined: the next block's gathers are in flight while this one
            // blends. Positions advance by 16 columns; the overlapping last block restarts.
            let mut pos = at(c0);
            let mut cur = fetch(pos);
            for k in 0..blocks {
                let next = if k + 1 < blocks {
                    pos = if k + 2 < blocks {
                        [0, 1, 2].map(|a| _mm512_add_ps(pos[a], step[a]))
                    } else {
                        at(start(k + 1))
                    };
                    fetch(pos)
                } else {
                    cur
                };
                let b8 = blend(cur);
                // SAFETY: start(k) + 16 ≤ c1 ≤ out.len().
                unsafe { _mm_storeu_si128(out.as_mut_ptr().add(start(k)) as *mut __m128i, b8) };
                cur = next;
            }
            c1
        }
    }

    /// A cell kernel chosen once per slice (one per slice on the stack, so the size
    /// difference of the variants costs nothing; a Box would cost an allocation).
    #[derive(Clone, Copy)]
    #[allow(clippy::large_enum_variant)]
    pub enum CellKernel {
        K16(Row16),
        K8(Row8),
    }

    impl CellKernel {
        pub fn prefetch(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize) {
            match self {
                CellKernel::K16(k) => k.prefetch(cells, s, c0, c1),
                CellKernel::K8(k) => k.prefetch(cells, s, c0, c1),
            }
        }
        pub fn row(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) -> usize {
            match self {
                CellKernel::K16(k) => k.row(cells, s, c0, c1, out),
                CellKernel::K8(k) => k.row(cells, s, c0, c1, out),
            }
        }
    }

    /// [`Row16`] on AVX2 + FMA: blocks of 16 columns as two 8-lane halves, with the same
    /// positions (one FMA at a block start, then +16·d per block), fractions, corner
    /// decoding, lerps and rounding, so it writes the bytes Row16 writes. It reads one
    /// 8-byte cell pair per pixel where the bricked kernel gathers four 32-bit words, which
    /// matters on cores with slow gathers (Zen 3).
    #[derive(Clone, Copy)]
    pub struct Row8 {
        xy_mul: __m256i,
        nz: __m256i,
        d: [__m256; 3],
        step: [__m256; 3],
        n: [usize; 3],
    }

    impl Row8 {
        /// None without AVX2 and FMA or when `n` does not fit the index arithmetic.
        pub fn new(d: [f32; 3], n: [usize; 3]) -> Option<Row8> {
            // SAFETY: the features were detected.
            (available() && super::cells_fit(n)).then(|| unsafe { Row8::setup(d, n) })
        }

        #[target_feature(enable = "avx2,fma")]
        unsafe fn setup(d: [f32; 3], n: [usize; 3]) -> Row8 {
            Row8 {
                xy_mul: _mm256_set1_epi32(1 | ((n[0] as i32) << 16)),
                nz: _mm256_set1_epi32(n[2] as i32),
                d: d.map(|v| _mm256_set1_ps(v)),
                step: d.map(|v| _mm256_set1_ps(16.0 * v)),
                n,
            }
        }

        /// Prefetches the cells of columns [c0, c1) (whole blocks of 8) of a later row into L2.
        pub fn prefetch(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize) {
            // SAFETY: `new` checked the features; a prefetch never faults, whatever the
            // address (the addresses are computed with wrapping arithmetic).
            unsafe { self.prefetch_avx2(cells, s, c0, c1) }
        }

        #[target_feature(enable = "avx2,fma")]
        unsafe fn prefetch_avx2(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize) {
            let base = cells.as_ptr() as *const i8;
            let lane = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
            let s = s.map(|v| _mm256_set1_ps(v));
            let mut c = c0;
            while c + 8 <= c1 {
                let cf = _mm256_add_ps(_mm256_set1_ps(c as f32), lane);
                let [x, y, z] = [0, 1, 2].map(|a| _mm256_fmadd_ps(cf, self.d[a], s[a]));
                let mut ib = [0u32; 8];
                // SAFETY: 32 bytes written into a 32-byte array.
                unsafe { _mm256_storeu_si256(ib.as_mut_ptr() as *mut _, self.index(x, y, z)) };
                for &i in &ib {
                    _mm_prefetch::<_MM_HINT_T1>(base.wrapping_add(4 * i as usize));
                }
                c += 8;
            }
        }

        /// Cell indices ⌊z⌋ + n_z·(⌊x⌋ + n_x·⌊y⌋) of coordinates ≥ 0.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        fn index(&self, x: __m256, y: __m256, z: __m256) -> __m256i {
            let (xi, yi, zi) = (_mm256_cvttps_epi32(x), _mm256_cvttps_epi32(y), _mm256_cvttps_epi32(z));
            let xy = _mm256_madd_epi16(_mm256_or_si256(xi, _mm256_slli_epi32::<16>(yi)), self.xy_mul);
            _mm256_add_epi32(_mm256_mullo_epi32(xy, self.nz), zi)
        }

        /// Samples columns [c0, c1) of the row starting at padded index `s`, 16 at a time
        /// (when there are at least 16); returns where the scalar remainder starts. Callers
        /// pass only columns that `inside_range` accepted.
        pub fn row(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) -> usize {
            let n = self.n;
            assert!(c1 <= out.len() && cells.len() > n[0] * n[1] * n[2]);
            // SAFETY: `new` checked the features; the cell indices are bounded as in
            // `Row16::row`, so each cell and the one after it lie inside `cells`.
            unsafe { self.row_avx2(cells, s, c0, c1, out) }
        }

        #[target_feature(enable = "avx2,fma")]
        unsafe fn row_avx2(&self, cells: &[u32], s: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) -> usize {
            if c1 < c0 + 16 {
                return c0;
            }
            let base = cells.as_ptr() as *const i64;
            let lanes = [
                _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0),
                _mm256_setr_ps(8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0),
            ];
            let offset_half = _mm256_set1_ps(32768.0 - 0.5);
            let (d, step) = (self.d, self.step);
            let s = s.map(|v| _mm256_set1_ps(v));
            let at = |c: usize| {
                lanes.map(|lane| {
                    let cf = _mm256_add_ps(_mm256_set1_ps(c as f32), lane);
                    [0, 1, 2].map(|a| _mm256_fmadd_ps(cf, d[a], s[a]))
                })
            };
            let blocks = (c1 - c0).div_ceil(16);
            let start = |k: usize| (c0 + 16 * k).min(c1 - 16);
            // Stage 1: fractions and the cell loads of 8 pixels.
            let fetch = |[x, y, z]: [__m256; 3]| {
                let f = [x, y, z].map(|v| _mm256_sub_ps(v, _mm256_floor_ps(v)));
                let mut ib = [0u32; 8];
                // SAFETY: 32 bytes written into a 32-byte array.
                unsafe { _mm256_storeu_si256(ib.as_mut_ptr() as *mut _, self.index(x, y, z)) };
                // Eight 8-byte loads instead of two 4-lane `vpgatherdq`: on Zen 3, random poses
                // 8.9–9.9 k slices/s against 7.7–7.8 k, the walk equal within the noise
                // (BENCHMARKS.md). Pixels 0, 1, 4, 5 fill the first register and 2, 3, 6, 7 the
                // second, so that one in-lane shuffle in `blend` restores pixel order.
                // SAFETY: see `row`: cells i and i + 1 lie inside `cells`, and an unaligned
                // 8-byte read there is in bounds.
                let q = |i: u32| unsafe { _mm_loadl_epi64(base.byte_add(4 * i as usize) as *const __m128i) };
                let pair = |a: u32, b: u32| {
                    _mm_castpd_si128(unsafe {
                        _mm_loadh_pd(_mm_castsi128_pd(q(a)), base.byte_add(4 * b as usize) as *const f64)
                    })
                };
                let g = (
                    _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(pair(ib[0], ib[1])), pair(ib[4], ib[5])),
                    _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(pair(ib[2], ib[3])), pair(ib[6], ib[7])),
                );
                (g, f)
            };
            // Stage 2: the trilinear blend of 8 pixels, as 8 u16 in 0…255.
            let blend = |((ga, gb), [fx, fy, fz]): ((__m256i, __m256i), [__m256; 3])| {
                let (ga, gb) = (_mm256_castsi256_ps(ga), _mm256_castsi256_ps(gb));
                let z0 = _mm256_castps_si256(_mm256_shuffle_ps::<0b10_00_10_00>(ga, gb));
                let z1 = _mm256_castps_si256(_mm256_shuffle_ps::<0b11_01_11_01>(ga, gb));
                let (byte1, e) = (_mm256_set1_epi32(0xFF00), _mm256_set1_epi32(0x4700_0000));
                let f32_of = |x: __m256i| _mm256_castsi256_ps(_mm256_or_si256(_mm256_and_si256(x, byte1), e));
                let split = |c: __m256i| {
                    [
                        f32_of(_mm256_slli_epi32::<8>(c)),
                        f32_of(c),
                        f32_of(_mm256_srli_epi32::<8>(c)),
                        f32_of(_mm256_srli_epi32::<16>(c)),
                    ]
                };
                let (a, b) = (split(z0), split(z1));
                let lerp = |f: __m256, a: __m256, b: __m256| _mm256_fmadd_ps(f, _mm256_sub_ps(b, a), a);
                let c00 = lerp(fx, a[0], a[1]);
                let c10 = lerp(fx, a[2], a[3]);
                let c01 = lerp(fx, b[0], b[1]);
                let c11 = lerp(fx, b[2], b[3]);
                let v = lerp(fz, lerp(fy, c00, c10), lerp(fy, c01, c11));
                let v = _mm256_cvttps_epi32(_mm256_sub_ps(v, offset_half));
                // 0 ≤ v ≤ 255 here: the unsigned packs equal Row16's unsigned saturation.
                _mm_packus_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v))
            };
            // The loads of up to GROUP blocks are issued before the first of them blends: the
            // loads of one block alone leave the core waiting on memory.
            const GROUP: usize = 10;
            type Fetched = ((__m256i, __m256i), [__m256; 3]);
            // Uninitialised: zeroing 3 KiB per row showed up in profiles; only slots written
            // in this group are read.
            let mut ring = [std::mem::MaybeUninit::<[Fetched; 2]>::uninit(); GROUP];
            let mut pos = at(c0);
            let mut k0 = 0;
            while k0 < blocks {
                let k1 = (k0 + GROUP).min(blocks);
                for (k, slot) in (k0..k1).zip(ring.iter_mut()) {
                    slot.write(pos.map(fetch));
                    // Positions as Row16 advances them: +16·d, the overlapping last block anew.
                    if k + 2 < blocks {
                        pos = pos.map(|p| [0, 1, 2].map(|a| _mm256_add_ps(p[a], step[a])));
                    } else if k + 1 < blocks {
                        pos = at(start(k + 1));
                    }
                }
                for (k, slot) in (k0..k1).zip(ring.iter()) {
                    // SAFETY: the loop above wrote slots 0…k1 − k0 of this group.
                    let [h0, h1] = unsafe { slot.assume_init() };
                    let b16 = _mm_packus_epi16(blend(h0), blend(h1));
                    // SAFETY: start(k) + 16 ≤ c1 ≤ out.len().
                    unsafe { _mm_storeu_si128(out.as_mut_ptr().add(start(k)) as *mut __m128i, b16) };
                }
                k0 = k1;
            }
            c1
        }
    }

    /// Samples columns [c0, c1) of one row (when there are at least 8); returns where the
    /// scalar remainder starts. Callers pass only columns that `inside_range` accepted.
    pub fn row(vol: &[u8], s: [f32; 3], d: [f32; 3], nb: [usize; 2], c0: usize, c1: usize, out: &mut [u8]) -> usize {
        assert!(available() && vol.len() < i32::MAX as usize && c1 <= out.len());
        // SAFETY: AVX2 and FMA were detected just above. Accepted samples have
        // 0 ≤ floor(x) < n − 1 on every axis, so their brick exists and the in-brick offset
        // plus BZ + BY + 1 stays inside it; each 4-byte gather ends at most 3 bytes past
        // that, which the next brick or the 4 trailing bytes of `vol` cover.
        unsafe { row_avx2(vol, s, d, [nb[0] as i32, nb[1] as i32], c0, c1, out) }
    }

    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2(
        vol: &[u8],
        s: [f32; 3],
        d: [f32; 3],
        nb: [i32; 2],
        c0: usize,
        c1: usize,
        out: &mut [u8],
    ) -> usize {
        if c1 < c0 + 8 {
            return c0;
        }
        let base = vol.as_ptr() as *const i32;
        let lane = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
        let (vby, vbz, vbyz) =
            (_mm256_set1_epi32(BY as i32), _mm256_set1_epi32(BZ as i32), _mm256_set1_epi32((BY + BZ) as i32));
        let (nbx, nby) = (_mm256_set1_epi32(nb[0]), _mm256_set1_epi32(nb[1]));
        let mask = _mm256_set1_epi32(B as i32 - 1);
        let ff = _mm256_set1_epi32(0xff);
        let half = _mm256_set1_ps(0.5);
        let (dx, dy, dz) = (_mm256_set1_ps(d[0]), _mm256_set1_ps(d[1]), _mm256_set1_ps(d[2]));
        let (sx, sy, sz) = (_mm256_set1_ps(s[0]), _mm256_set1_ps(s[1]), _mm256_set1_ps(s[2]));
        const SHIFT: i32 = B.trailing_zeros() as i32;
        const BRICK_SHIFT: i32 = BRICK_BYTES.trailing_zeros() as i32;
        let mut c = c0;
        loop {
            // The last block overlaps the previous one instead of leaving a scalar tail.
            let start = c.min(c1 - 8);
            let cf = _mm256_add_ps(_mm256_set1_ps(start as f32), lane);
            let x = _mm256_fmadd_ps(cf, dx, sx);
            let y = _mm256_fmadd_ps(cf, dy, sy);
            let z = _mm256_fmadd_ps(cf, dz, sz);
            // Coordinates are ≥ 0 here, so truncation is floor.
            let (xi, yi, zi) = (_mm256_cvttps_epi32(x), _mm256_cvttps_epi32(y), _mm256_cvttps_epi32(z));
            let fx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(xi));
            let fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(yi));
            let fz = _mm256_sub_ps(z, _mm256_cvtepi32_ps(zi));
            let (bx, by, bz) =
                (_mm256_srai_epi32::<SHIFT>(xi), _mm256_srai_epi32::<SHIFT>(yi), _mm256_srai_epi32::<SHIFT>(zi));
            let brick =
                _mm256_add_epi32(bx, _mm256_mullo_epi32(nbx, _mm256_add_epi32(by, _mm256_mullo_epi32(nby, bz))));
            let local = _mm256_add_epi32(
                _mm256_and_si256(xi, mask),
                _mm256_add_epi32(
                    _mm256_mullo_epi32(_mm256_and_si256(yi, mask), vby),
                    _mm256_mullo_epi32(_mm256_and_si256(zi, mask), vbz),
                ),
            );
            let idx = _mm256_add_epi32(_mm256_slli_epi32::<BRICK_SHIFT>(brick), local);
            // SAFETY: see `row`: every gathered 4-byte word lies inside `vol`.
            let (g00, g10, g01, g11) = unsafe {
                (
                    _mm256_i32gather_epi32::<1>(base, idx),
                    _mm256_i32gather_epi32::<1>(base, _mm256_add_epi32(idx, vby)),
                    _mm256_i32gather_epi32::<1>(base, _mm256_add_epi32(idx, vbz)),
                    _mm256_i32gather_epi32::<1>(base, _mm256_add_epi32(idx, vbyz)),
                )
            };
            let lerp_x = |g: __m256i| {
                let lo = _mm256_cvtepi32_ps(_mm256_and_si256(g, ff));
                let hi = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(g), ff));
                _mm256_fmadd_ps(fx, _mm256_sub_ps(hi, lo), lo)
            };
            let (c00, c10, c01, c11) = (lerp_x(g00), lerp_x(g10), lerp_x(g01), lerp_x(g11));
            let a = _mm256_fmadd_ps(fy, _mm256_sub_ps(c10, c00), c00);
            let b = _mm256_fmadd_ps(fy, _mm256_sub_ps(c11, c01), c01);
            let v = _mm256_cvttps_epi32(_mm256_add_ps(_mm256_fmadd_ps(fz, _mm256_sub_ps(b, a), a), half));
            // 8 × i32 → 8 × u8 (saturating packs keep 0…255).
            let w16 = _mm_packus_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
            let b8 = _mm_packus_epi16(w16, w16);
            out[start..start + 8].copy_from_slice(&_mm_cvtsi128_si64(b8).to_le_bytes());
            c = start + 8;
            if c >= c1 {
                return c1;
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod simd {
    pub fn available() -> bool {
        false
    }
    pub fn avx512_available() -> bool {
        false
    }
    pub struct Row16;
    pub struct Row8;
    impl Row16 {
        pub fn new(_: [f32; 3], _: [usize; 3]) -> Option<Row16> {
            None
        }
    }
    impl Row8 {
        pub fn new(_: [f32; 3], _: [usize; 3]) -> Option<Row8> {
            None
        }
    }
    pub enum CellKernel {
        K16(Row16),
        K8(Row8),
    }
    impl CellKernel {
        pub fn prefetch(&self, _: &[u32], _: [f32; 3], _: usize, _: usize) {}
        pub fn row(&self, _: &[u32], _: [f32; 3], c0: usize, _: usize, _: &mut [u8]) -> usize {
            c0
        }
    }
    pub fn row(_: &[u8], _: [f32; 3], _: [f32; 3], _: [usize; 2], c0: usize, _: usize, _: &mut [u8]) -> usize {
        c0
    }
}

/// Columns c in [c0, c1) whose samples s + c·d lie in [0, lim) on every axis, with a margin
/// so that floor + 1 stays inside the padded grid.
fn inside_range(s: [f64; 3], d: [f64; 3], inv: [f64; 3], lim: [f64; 3], w: usize) -> (usize, usize) {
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
        // Reciprocals (once per slice) instead of divisions; EPS covers their rounding.
        let (t0, t1) = ((a0 - s[a]) * inv[a], (a1 - s[a]) * inv[a]);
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
    let owned;
    let v8: &[u8] = match &volume.voxels {
        crate::volume::Voxels::U8(v) => v,
        _ => {
            owned = volume.to_u8();
            &owned
        }
    };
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
pub use scan_model::nonzero_fraction;

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::simd::{Row8, Row16};
    use crate::noise::Rng;

    /// The cell kernels' arithmetic, one pixel at a time in f32 (`mul_add` is the same fused,
    /// correctly rounded operation as the vector FMAs): positions per 16-column block, the
    /// corners as 32768 + byte, three levels of lerps, then truncation of v − 32767.5.
    fn model_row(cells: &[u32], n: [usize; 3], s: [f32; 3], d: [f32; 3], c0: usize, c1: usize, out: &mut [u8]) {
        let at = |c: usize| -> [[f32; 3]; 16] {
            std::array::from_fn(|l| std::array::from_fn(|a| (c as f32 + l as f32).mul_add(d[a], s[a])))
        };
        let blocks = (c1 - c0).div_ceil(16);
        let start = |k: usize| (c0 + 16 * k).min(c1 - 16);
        let mut pos = at(c0);
        for k in 0..blocks {
            for (l, p) in pos.iter().enumerate() {
                let i = p.map(|v| v as usize);
                let [fx, fy, fz] = p.map(|v| v - v.floor());
                let idx = i[2] + n[2] * (i[0] + n[0] * i[1]);
                let corner = |j: usize| 32768.0 + (cells[idx + j / 4] >> (8 * (j % 4)) & 0xff) as f32;
                let lerp = |f: f32, a: f32, b: f32| f.mul_add(b - a, a);
                let c00 = lerp(fx, corner(0), corner(1));
                let c10 = lerp(fx, corner(2), corner(3));
                let c01 = lerp(fx, corner(4), corner(5));
                let c11 = lerp(fx, corner(6), corner(7));
                let v = lerp(fz, lerp(fy, c00, c10), lerp(fy, c01, c11));
                out[start(k) + l] = ((v - 32767.5) as i32).clamp(0, 255) as u8;
            }
            if k + 2 < blocks {
                pos = pos.map(|p| std::array::from_fn(|a| p[a] + 16.0 * d[a]));
            } else if k + 1 < blocks {
                pos = at(start(k + 1));
            }
        }
    }

    #[test]
    fn cell_kernels_follow_the_model_byte_for_byte() {
        if !super::simd::available() {
            eprintln!("SKIP: this CPU has no AVX2 + FMA");
            return;
        }
        let n = [40usize, 30, 50];
        let mut rng = Rng::new(9);
        let cells: Vec<u32> = (0..n.iter().product::<usize>() + 1).map(|_| rng.next_u64() as u32).collect();
        let mut rows = 0;
        for width in [16usize, 17, 31, 32, 33, 100, 150] {
            for _ in 0..40 {
                // A row inside the padded grid on every axis, in any direction.
                let r = 0.25 * (100.0 / width as f64).min(1.0); // |d|·(c1 + 4) < 27 voxels
                let d: [f32; 3] = std::array::from_fn(|_| rng.range(-r, r) as f32);
                let c0 = (rng.next_u64() % 5) as usize;
                let c1 = c0 + width;
                let s: [f32; 3] = std::array::from_fn(|a| {
                    let (lo, hi) = (d[a].min(0.0) * c1 as f32, d[a].max(0.0) * c1 as f32);
                    rng.range(1.0 - lo as f64, (n[a] - 2) as f64 - hi as f64) as f32
                });
                let mut want = vec![0u8; c1 + 3];
                model_row(&cells, n, s, d, c0, c1, &mut want);
                let mut got = vec![0u8; c1 + 3];
                assert_eq!(Row8::new(d, n).unwrap().row(&cells, s, c0, c1, &mut got), c1);
                assert_eq!(got[c0..c1], want[c0..c1], "Row8, width {width}, s {s:?}, d {d:?}");
                if let Some(k) = Row16::new(d, n) {
                    let mut got = vec![0u8; c1 + 3];
                    assert_eq!(k.row(&cells, s, c0, c1, &mut got), c1);
                    assert_eq!(got[c0..c1], want[c0..c1], "Row16, width {width}");
                }
                rows += 1;
            }
        }
        assert_eq!(rows, 280);
        // Fewer than 16 columns are left to the scalar loop.
        assert_eq!(Row8::new([0.1; 3], n).unwrap().row(&cells, [5.0; 3], 0, 15, &mut [0; 15]), 0);
    }
}

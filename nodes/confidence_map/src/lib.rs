//! confidence_map: random-walk ultrasound confidence maps (Karamalis et al. 2012), computed
//! exactly as the authors' public code (and MONAI ≥ 1.4 `UltrasoundConfidenceMap`) does.
//!
//! Input: a B-mode image, row-major, `height × width`, any numeric range (rows are depth,
//! row 0 at the transducer). Output: a map of the same size in [0, 1], row 0 = 1 (source),
//! last row = 0 (sink): the probability that a random walk from a pixel reaches the
//! transducer before the bottom. Parameters α (attenuation), β (edge sensitivity), γ
//! (horizontal/diagonal penalty) are dimensionless; defaults 2, 90, 0.05.
//!
//! The linear system's pattern depends only on the image size, so [`ConfidenceSolver`] does
//! the symbolic Cholesky work (geometric nested-dissection ordering) once per size and only
//! the numeric factorization and solve per frame. [`roi`] has the acoustic-shadow ROI means.
//! [`batch`] computes exact maps of several images of one size at once (one f64 per image
//! in each SIMD lane, 1.4–1.9× the throughput with AVX2), [`fast`] the reduced-accuracy map of
//! a downsampled image, [`node`] the ROS 2 node's core.

pub mod batch;
pub mod fast;
pub mod node;
pub mod npy;
pub mod ordering;
pub mod png_gray;
pub mod roi;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
use faer::sparse::linalg::cholesky::supernodal::SupernodalLltRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{Par, Side};

/// Parameters of the confidence map (DESIGN.md §6); `Default` = the paper's values.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Params {
    /// Beer–Lambert attenuation: row r is weighted by 1 − exp(−α·r/(H−1)).
    pub alpha: f64,
    /// Sensitivity of the edge weights w = exp(−β·s) to intensity differences.
    pub beta: f64,
    /// Penalty added to the normalised differences of horizontal and diagonal edges.
    pub gamma: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params { alpha: 2.0, beta: 90.0, gamma: 0.05 }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v) in [("alpha", self.alpha), ("beta", self.beta), ("gamma", self.gamma)] {
            if !v.is_finite() || v < 0.0 {
                return Err(Error::Param(format!("{name} must be finite and ≥ 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Why a map could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("image is {height}x{width}: a confidence map needs at least 2 rows and 1 column")]
    TooSmall { height: usize, width: usize },
    #[error("image buffer holds {len} pixels, but {height}x{width} needs {need}")]
    Size { len: usize, height: usize, width: usize, need: usize },
    #[error("pixel {index} (row {row}, column {col}) is {value}: images must be finite")]
    NotFinite { index: usize, row: usize, col: usize, value: f64 },
    #[error("invalid parameter: {0}")]
    Param(String),
    #[error("sparse Cholesky failed: {0}")]
    Solver(String),
}

/// Supernode amalgamation thresholds (columns, zero fraction), tuned on 150×150 with
/// `cargo run --release -p confidence_map --example tune`.
pub(crate) const DEFAULT_RELAX: &[(usize, f64)] = &[(8, 1.0), (32, 0.6), (128, 0.2), (usize::MAX, 0.05)];

const EPS: f64 = f64::EPSILON; // MATLAB's eps = numpy's finfo(float64).eps = 2^-52
const W_FLOOR: f64 = 1.0e-5; // the official code's EPSILON = 10e-6

/// Cached symbolic factorization and buffers for one image size.
pub struct ConfidenceSolver {
    height: usize,
    width: usize,
    /// Lower triangle of P·L_UU·Pᵀ in CSC, P the fill-reducing ordering: the matrix is
    /// assembled already permuted, so the numeric phase does no permutation of its own.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// Position in `values` of each entry in assembly order (natural row-major pixels: the
    /// diagonal, then the right, down-left, down and down-right neighbours).
    slot: Vec<usize>,
    /// `perm[u]` = eliminated position of interior pixel u (row-major).
    perm: Vec<usize>,
    /// The same pattern, validated once (faer checks a borrowed pattern on every use).
    checked: Option<SymbolicSparseColMat<usize>>,
    x: Vec<f64>,
    /// Scratch for a supernode's pattern entries of x in the backward solve.
    gathered: Vec<f64>,
    symbolic: Option<SymbolicCholesky<usize>>,

    l_values: Vec<f64>,
    stack: MemBuffer,
    // Per-frame scratch: weighted image, edge weights by kind, rhs.
    img: Vec<f64>,
    wv: Vec<f64>,
    wh: Vec<f64>,
    wd1: Vec<f64>,
    wd2: Vec<f64>,
    rhs: Vec<f64>,
}

/// Fill-reducing ordering of the sparse Cholesky (both exact; they differ in speed only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ordering {
    /// Geometric nested dissection of the pixel grid (the default: fastest at 150×150).
    #[default]
    NestedDissection,
    /// faer's general supernodal Cholesky with approximate minimum degree.
    Amd,
}

impl ConfidenceSolver {
    /// Prepares the solver for `height × width` images (symbolic work happens here).
    pub fn new(height: usize, width: usize) -> Result<Self, Error> {
        Self::with_ordering(height, width, Ordering::default())
    }

    pub fn with_ordering(height: usize, width: usize, ordering: Ordering) -> Result<Self, Error> {
        Self::with_options(height, width, ordering, ordering::DEFAULT_LEAF, Some(DEFAULT_RELAX))
    }

    /// Full control over the symbolic phase (for tuning; see `sononav bench confidence`).
    #[doc(hidden)]
    pub fn with_options(
        height: usize,
        width: usize,
        ordering: Ordering,
        leaf: usize,
        relax: Option<&[(usize, f64)]>,
    ) -> Result<Self, Error> {
        if height < 2 || width < 1 {
            return Err(Error::TooSmall { height, width });
        }
        let ni = height - 2; // interior rows
        let n = ni * width;
        let (col_ptr, row_idx) = natural_pattern(ni, width, true);
        let values = vec![0.0; row_idx.len()];
        let mut solver = ConfidenceSolver {
            height,
            width,
            col_ptr,
            row_idx,
            values,
            slot: vec![],
            perm: (0..=n).collect(),
            checked: None,
            x: vec![0.0; n + 1],
            gathered: vec![0.0; n + 1],
            symbolic: None,
            l_values: vec![],
            stack: MemBuffer::new(faer::dyn_stack::StackReq::EMPTY),
            img: vec![0.0; height * width],
            wv: vec![0.0; (height - 1) * width],
            wh: vec![0.0; height * width.saturating_sub(1)],
            wd1: vec![0.0; (height - 1) * width.saturating_sub(1)],
            wd2: vec![0.0; (height - 1) * width.saturating_sub(1)],
            rhs: vec![0.0; n],
        };
        if n > 0 {
            let params = CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: faer::sparse::linalg::SupernodalThreshold::FORCE_SUPERNODAL,
                supernodal_params: faer::sparse::linalg::SymbolicSupernodalParams { relax },
                ..Default::default()
            };
            let symbolic_err = |e| Error::Solver(format!("symbolic factorization: {e:?}"));
            let mut inv = match ordering {
                Ordering::NestedDissection => ordering::nested_dissection_with_leaf(ni, width, leaf).1,
                Ordering::Amd => {
                    let (ptr, idx) = natural_pattern(ni, width, false);
                    let a = SymbolicSparseColMatRef::new_checked(n, n, &ptr, None, &idx);
                    let s = factorize_symbolic_cholesky(a, Side::Lower, SymmetricOrdering::Amd, params)
                        .map_err(symbolic_err)?;
                    let (_, inv) = s.perm().expect("AMD gives a permutation").arrays();
                    inv.to_vec()
                }
            };
            inv.push(n); // the source node is eliminated last
            solver.permute_pattern(inv);
            // faer's symbolic phase reads an unpermuted matrix as its upper triangle.
            let (up_ptr, up_idx) = transpose_pattern(n + 1, &solver.col_ptr, &solver.row_idx);
            let a = SymbolicSparseColMatRef::new_checked(n + 1, n + 1, &up_ptr, None, &up_idx);
            let symbolic = factorize_symbolic_cholesky(a, Side::Lower, SymmetricOrdering::Identity, params)
                .map_err(symbolic_err)?;
            if !matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_)) {
                return Err(Error::Solver("the symbolic factorization is not supernodal".into()));
            }
            let req = symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
            solver.checked = Some(SymbolicSparseColMat::new_checked(
                n + 1,
                n + 1,
                solver.col_ptr.clone(),
                None,
                solver.row_idx.clone(),
            ));
            solver.l_values = vec![0.0; symbolic.len_val()];
            solver.stack = MemBuffer::new(req);
            solver.symbolic = Some(symbolic);
        }
        Ok(solver)
    }

    /// Replaces the natural pattern by that of P·A·Pᵀ (`perm[u]` = new index of u), keeping
    /// where each natural entry goes.
    fn permute_pattern(&mut self, perm: Vec<usize>) {
        let n = perm.len();
        let mut entries: Vec<(usize, usize, usize)> = Vec::with_capacity(self.row_idx.len());
        for j in 0..n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                let (a, b) = (perm[self.row_idx[k]], perm[j]);
                entries.push((a.min(b), a.max(b), k)); // (column, row) of the lower triangle
            }
        }
        entries.sort_unstable();
        self.slot = vec![0; entries.len()];
        self.col_ptr = vec![0; n + 1];
        self.row_idx = Vec::with_capacity(entries.len());
        for (pos, &(col, row, k)) in entries.iter().enumerate() {
            self.col_ptr[col + 1] += 1;
            self.row_idx.push(row);
            self.slot[k] = pos;
        }
        for j in 0..n {
            self.col_ptr[j + 1] += self.col_ptr[j];
        }
        self.perm = perm;
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn width(&self) -> usize {
        self.width
    }

    /// Nonzeros of the Cholesky factor (a measure of the ordering's quality).
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// Computes the map of a row-major image into `out` (same size).
    pub fn compute_into<T: Copy + Into<f64>>(
        &mut self,
        image: &[T],
        params: &Params,
        out: &mut [f64],
    ) -> Result<(), Error> {
        let (h, w) = (self.height, self.width);
        let need = h * w;
        if image.len() != need {
            return Err(Error::Size { len: image.len(), height: h, width: w, need });
        }
        if out.len() != need {
            return Err(Error::Size { len: out.len(), height: h, width: w, need });
        }
        self.prepare(image, params)?;
        // Boundary rows.
        out[..w].fill(1.0);
        out[(h - 1) * w..].fill(0.0);
        let (Some(symbolic), Some(pattern)) = (self.symbolic.as_ref(), self.checked.as_ref()) else { return Ok(()) };
        let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else { unreachable!("checked in new") };
        let n = self.rhs.len() + 1; // with the source node
        let a = SparseColMatRef::new(pattern.as_ref(), &self.values);
        symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                a,
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.stack),
                Default::default(),
            )
            .map_err(|e| Error::Solver(format!("numeric factorization: {e:?}")))?;
        let llt = SupernodalLltRef::new(sn, &self.l_values);
        // The source's row of the factor is y = L⁻¹·rhs: the forward solve came with the
        // factorization. Only Lᵀ·x = y remains (the source's own entry of x is 0).
        self.x.fill(0.0);
        for k in 0..sn.n_supernodes() {
            let s = llt.supernode(k);
            let (start, m) = (s.start(), s.val());
            let source = if s.pattern().last() == Some(&(n - 1)) {
                m.nrows() - 1
            } else if start + m.ncols() == n {
                n - 1 - start // the source is this supernode's own last column
            } else {
                continue;
            };
            for j in 0..m.ncols().min(n - 1 - start) {
                self.x[start + j] = m[(source, j)];
            }
        }
        // Lᵀ·x = y, supernode by supernode from the last: each panel is column-major with
        // its diagonal block on top, so x_j takes two dot products with a contiguous column
        // (small panels make faer's general kernels mostly dispatch overhead here).
        let col_ptr = sn.col_ptr_for_val();
        for k in (0..sn.n_supernodes()).rev() {
            let s = llt.supernode(k);
            let (start, size, pattern) = (s.start(), s.val().ncols(), s.pattern());
            let vals = &self.l_values[col_ptr[k]..col_ptr[k + 1]];
            let nrows = size + pattern.len();
            let tmp = &mut self.gathered[..pattern.len()];
            for (t, &r) in tmp.iter_mut().zip(pattern) {
                *t = self.x[r];
            }
            let xs = &mut self.x[start..start + size];
            for j in (0..size).rev() {
                let col = &vals[j * nrows..(j + 1) * nrows];
                let (head, tail) = xs.split_at_mut(j + 1);
                let acc = dot(&col[size..], tmp) + dot(&col[j + 1..size], tail);
                head[j] = (head[j] - acc) / col[j];
            }
        }
        for (o, &p) in out[w..(h - 1) * w].iter_mut().zip(&self.perm) {
            *o = self.x[p];
        }
        Ok(())
    }

    /// Validates the parameters, computes the edge weights and assembles the system
    /// (`values`, `rhs`) for one image of the solver's size.
    fn prepare<T: Copy + Into<f64>>(&mut self, image: &[T], params: &Params) -> Result<(), Error> {
        params.validate()?;
        self.edge_weights(image, params)?;
        self.assemble();
        Ok(())
    }

    /// Computes the map of a row-major image.
    pub fn compute<T: Copy + Into<f64>>(&mut self, image: &[T], params: &Params) -> Result<Vec<f64>, Error> {
        let mut out = vec![0.0; self.height * self.width];
        self.compute_into(image, params, &mut out)?;
        Ok(out)
    }

    /// Steps 1–3 of DESIGN.md §6: normalise, attenuate, edge weights w = exp(−β·s) + 1e-5.
    fn edge_weights<T: Copy + Into<f64>>(&mut self, image: &[T], p: &Params) -> Result<(), Error> {
        let (h, w) = (self.height, self.width);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (i, v) in image.iter().enumerate() {
            let v: f64 = (*v).into();
            if !v.is_finite() {
                return Err(Error::NotFinite { index: i, row: i / w, col: i % w, value: v });
            }
            lo = lo.min(v);
            hi = hi.max(v);
        }
        // Reciprocals instead of per-element divisions: the map moves by ~1e-16, far inside
        // the 1e-6 agreement with the official code.
        let inv_range = 1.0 / (hi - lo + EPS);
        for r in 0..h {
            // numpy linspace(0, 1, H)[r] = r * (1 / (H − 1)) — the step is computed first.
            let depth = if h > 1 { r as f64 * (1.0 / (h - 1) as f64) } else { 0.0 };
            let att = 1.0 - (-p.alpha * depth).exp();
            for c in 0..w {
                let i = r * w + c;
                self.img[i] = ((image[i].into() - lo) * inv_range) * att;
            }
        }
        // Absolute differences by edge kind, branch-free per row so the loops vectorise, with
        // the maxima of the vertical and of the penalised kinds.
        let img = &self.img;
        let (mut vmax, mut omax) = ([0.0f64; 8], [0.0f64; 8]);
        for r in 0..h {
            let row = &img[r * w..(r + 1) * w];
            absdiff_into(&row[..w - 1], &row[1..], &mut self.wh[r * (w - 1)..(r + 1) * (w - 1)], &mut omax);
            if r + 1 < h {
                let next = &img[(r + 1) * w..(r + 2) * w];
                absdiff_into(row, next, &mut self.wv[r * w..(r + 1) * w], &mut vmax);
                let d = r * (w - 1)..(r + 1) * (w - 1);
                absdiff_into(&row[..w - 1], &next[1..], &mut self.wd1[d.clone()], &mut omax);
                absdiff_into(&row[1..], &next[..w - 1], &mut self.wd2[d], &mut omax);
            }
        }
        let (vmax, omax) = (vmax.iter().fold(0.0f64, |a, &b| a.max(b)), omax.iter().fold(0.0f64, |a, &b| a.max(b)));
        // First normalisation (the diagonal's zeros make the minimum 0), then the penalty; the
        // second normalisation's maximum follows from the raw maxima, since rounding is
        // monotone, so one pass per kind computes w = exp(−β·s/max s) + 1e-5.
        let inv_d1 = 1.0 / (vmax.max(omax) + EPS);
        let smax = (vmax * inv_d1).max(if w > 1 { omax * inv_d1 + p.gamma } else { 0.0 });
        let inv_d2 = 1.0 / (smax + EPS);
        let beta = p.beta;
        for g in self.wv.iter_mut() {
            *g = exp_nonpositive(-beta * ((*g * inv_d1) * inv_d2)) + W_FLOOR;
        }
        for g in self.wh.iter_mut().chain(self.wd1.iter_mut()).chain(self.wd2.iter_mut()) {
            *g = exp_nonpositive(-beta * ((*g * inv_d1 + p.gamma) * inv_d2)) + W_FLOOR;
        }
        Ok(())
    }

    /// L_UU values (lower triangle, pattern order) and rhs = −L_UM·x_M (top row = 1).
    fn assemble(&mut self) {
        let (h, w) = (self.height, self.width);
        let ni = h - 2;
        if ni == 0 {
            return; // only the two boundary rows: nothing to solve
        }
        let (wv, wh, wd1, wd2) = (&self.wv, &self.wh, &self.wd1, &self.wd2);
        let mut k = 0;
        for ri in 0..ni {
            let r = ri + 1; // image row
            for c in 0..w {
                // Degree: all 8 neighbours inside the image (seeds included).
                let up = wv[(r - 1) * w + c];
                let down = wv[r * w + c];
                let left = if c > 0 { wh[r * (w - 1) + c - 1] } else { 0.0 };
                let right = if c + 1 < w { wh[r * (w - 1) + c] } else { 0.0 };
                let ul = if c > 0 { wd1[(r - 1) * (w - 1) + c - 1] } else { 0.0 };
                let ur = if c + 1 < w { wd2[(r - 1) * (w - 1) + c] } else { 0.0 };
                let dr = if c + 1 < w { wd1[r * (w - 1) + c] } else { 0.0 };
                let dl = if c > 0 { wd2[r * (w - 1) + c - 1] } else { 0.0 };
                self.values[self.slot[k]] = up + down + left + right + ul + ur + dr + dl;
                k += 1;
                self.rhs[ri * w + c] = if r == 1 { up + ul + ur } else { 0.0 };
                if c + 1 < w {
                    self.values[self.slot[k]] = -right;
                    k += 1;
                }
                if ri + 1 < ni {
                    if c > 0 {
                        self.values[self.slot[k]] = -dl;
                        k += 1;
                    }
                    self.values[self.slot[k]] = -down;
                    k += 1;
                    if c + 1 < w {
                        self.values[self.slot[k]] = -dr;
                        k += 1;
                    }
                }
                if ri == 0 {
                    self.values[self.slot[k]] = up + ul + ur;
                    k += 1;
                }
            }
        }
        // The source's diagonal: SPD needs β > rhsᵀ·L_UU⁻¹·rhs = rhsᵀ·x ≤ Σ rhs (0 ≤ x ≤ 1).
        let total: f64 = self.rhs[..w].iter().sum();
        self.values[self.slot[k]] = 2.0 * total + 1.0;
        k += 1;
        debug_assert_eq!(k, self.values.len());
    }
}

/// a·b with 8 partial sums (so it vectorises).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let mut k = 0;
    while k + 8 <= n {
        for l in 0..8 {
            acc[l] += a[k + l] * b[k + l];
        }
        k += 8;
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for l in k..n {
        sum += a[l] * b[l];
    }
    sum
}

/// out = |a − b| elementwise, folding the maxima into 8 lanes.
#[inline]
fn absdiff_into(a: &[f64], b: &[f64], out: &mut [f64], max: &mut [f64; 8]) {
    let n = out.len().min(a.len()).min(b.len());
    let (a, b, out) = (&a[..n], &b[..n], &mut out[..n]);
    let mut k = 0;
    while k + 8 <= n {
        for l in 0..8 {
            let g = (a[k + l] - b[k + l]).abs();
            out[k + l] = g;
            max[l] = if g > max[l] { g } else { max[l] };
        }
        k += 8;
    }
    for l in k..n {
        let g = (a[l] - b[l]).abs();
        out[l] = g;
        max[0] = max[0].max(g);
    }
}

/// exp(x) for x ≤ 0 within 2 ulp, as straight-line arithmetic that vectorises (libm's exp
/// does not): x = n·ln2 + r with |r| ≤ ln2/2 (Cody–Waite split of ln2), e^r by its Taylor
/// series to r¹³ (truncation < 4e-18), 2ⁿ put into the exponent bits. Below −708 the result
/// is clamped to e^−708 ≈ 3e-308, which the weights' 1e-5 floor absorbs.
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²: adding it rounds to an integer
    // fdlibm's split of ln 2: the high part has 21 trailing zero bits, so n·LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    let x = if x < -708.0 { -708.0 } else { x };
    let t = x * std::f64::consts::LOG2_E + SHIFT;
    let n = t - SHIFT;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut p = INV_FACTORIAL[13];
    for &c in INV_FACTORIAL[..13].iter().rev() {
        p = p * r + c;
    }
    let n = t.to_bits() as i64 - SHIFT.to_bits() as i64;
    p * f64::from_bits(((n + 1023) as u64) << 52)
}

/// 1/k! for k = 0…13.
const INV_FACTORIAL: [f64; 14] = [
    1.0,
    1.0,
    0.5,
    0.16666666666666666,
    0.041666666666666664,
    0.008333333333333333,
    0.001388888888888889,
    0.0001984126984126984,
    2.48015873015873e-05,
    2.7557319223985893e-06,
    2.755731922398589e-07,
    2.505210838544172e-08,
    2.08767569878681e-09,
    1.6059043836821613e-10,
];

/// Lower triangle of L_UU for `ni` interior rows of `width` pixels in natural (row-major)
/// order, CSC. With `source`, one more node n = ni·width joins it, adjacent to the first
/// interior row with the right-hand side as its entries: its row of the Cholesky factor is
/// then y = L⁻¹·rhs, the forward solve done by the factorization itself.
fn natural_pattern(ni: usize, width: usize, source: bool) -> (Vec<usize>, Vec<usize>) {
    let n = ni * width;
    let mut col_ptr = Vec::with_capacity(n + 2);
    let mut row_idx = Vec::with_capacity(n * 5 + width + 1);
    col_ptr.push(0);
    for r in 0..ni {
        for c in 0..width {
            let u = r * width + c;
            row_idx.push(u);
            if c + 1 < width {
                row_idx.push(u + 1);
            }
            if r + 1 < ni {
                if c > 0 {
                    row_idx.push(u + width - 1);
                }
                row_idx.push(u + width);
                if c + 1 < width {
                    row_idx.push(u + width + 1);
                }
            }
            if source && r == 0 {
                row_idx.push(n);
            }
            col_ptr.push(row_idx.len());
        }
    }
    if source {
        row_idx.push(n);
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx)
}

/// The CSC pattern of the transpose (sorted rows).
fn transpose_pattern(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut ptr = vec![0; n + 1];
    for &i in row_idx {
        ptr[i + 1] += 1;
    }
    for j in 0..n {
        ptr[j + 1] += ptr[j];
    }
    let mut next = ptr.clone();
    let mut idx = vec![0; row_idx.len()];
    for j in 0..n {
        for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
            idx[next[i]] = j;
            next[i] += 1;
        }
    }
    (ptr, idx)
}

/// One-shot convenience: the map of a row-major `height × width` image.
pub fn confidence_map<T: Copy + Into<f64>>(
    image: &[T],
    height: usize,
    width: usize,
    params: &Params,
) -> Result<Vec<f64>, Error> {
    if height.checked_mul(width) != Some(image.len()) {
        return Err(Error::Size { len: image.len(), height, width, need: height.saturating_mul(width) });
    }
    ConfidenceSolver::new(height, width)?.compute(image, params)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The random-walk equations hold at every interior pixel: deg·x_u = Σ w·x_neighbour, with
    /// the boundary rows fixed (checks the bordered forward solve and the backward solve).
    #[test]
    fn interior_pixels_satisfy_the_random_walk_equations() {
        for (h, w) in [(40, 31), (3, 5), (17, 1), (64, 64)] {
            let img: Vec<f64> = (0..h * w).map(|i| ((i * 7919 + 13) % 251) as f64).collect();
            let mut s = ConfidenceSolver::new(h, w).unwrap();
            let x = s.compute(&img, &Params::default()).unwrap();
            let (wv, wh, wd1, wd2) = (&s.wv, &s.wh, &s.wd1, &s.wd2);
            let mut worst: f64 = 0.0;
            for r in 1..h - 1 {
                for c in 0..w {
                    let mut terms =
                        vec![(wv[(r - 1) * w + c], x[(r - 1) * w + c]), (wv[r * w + c], x[(r + 1) * w + c])];
                    if c > 0 {
                        terms.push((wh[r * (w - 1) + c - 1], x[r * w + c - 1]));
                        terms.push((wd1[(r - 1) * (w - 1) + c - 1], x[(r - 1) * w + c - 1]));
                        terms.push((wd2[r * (w - 1) + c - 1], x[(r + 1) * w + c - 1]));
                    }
                    if c + 1 < w {
                        terms.push((wh[r * (w - 1) + c], x[r * w + c + 1]));
                        terms.push((wd2[(r - 1) * (w - 1) + c], x[(r - 1) * w + c + 1]));
                        terms.push((wd1[r * (w - 1) + c], x[(r + 1) * w + c + 1]));
                    }
                    let deg: f64 = terms.iter().map(|t| t.0).sum();
                    let flow: f64 = terms.iter().map(|t| t.0 * t.1).sum();
                    worst = worst.max((deg * x[r * w + c] - flow).abs() / deg);
                }
            }
            assert!(worst < 1e-12, "{h}×{w}: relative residual {worst:e}");
        }
    }

    #[test]
    fn vectorisable_exp_is_within_2_ulp_of_libm() {
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let x = -708.0 * (i as f64 / 200_000.0).powi(3);
            let (a, b) = (exp_nonpositive(x), x.exp());
            worst = worst.max((a - b).abs() / b);
        }
        assert!(worst <= 2.0 * f64::EPSILON, "relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-0.0), 1.0);
        assert!(exp_nonpositive(-1e300) < 1e-300 && exp_nonpositive(f64::NEG_INFINITY) >= 0.0);
    }

    #[test]
    fn both_orderings_give_the_same_map() {
        let (h, w) = (23, 17);
        let img: Vec<f64> = (0..h * w).map(|i| ((i * 7919) % 251) as f64).collect();
        let p = Params::default();
        let a = ConfidenceSolver::with_ordering(h, w, Ordering::NestedDissection).unwrap().compute(&img, &p).unwrap();
        let b = ConfidenceSolver::with_ordering(h, w, Ordering::Amd).unwrap().compute(&img, &p).unwrap();
        let d = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(d < 1e-12, "orderings differ by {d:e}");
    }
}

//! Lane-batched exact maps: up to [`BatchSolver::lanes`] images of one size solved at once,
//! for callers that have several images in hand (a vector of RL environments, a bag replay).
//!
//! Every scalar of the supernodal Cholesky factorization becomes a vector holding that entry
//! for each image ([`F64x4`], one AVX2 register; [`F64x8`], one AVX-512 register, opt-in):
//! f64, so each map is the one-image solver's to rounding. The pattern, the bordering with a
//! source node and the nested-dissection ordering are [`ConfidenceSolver`]'s, so the ~2 000
//! supernodes' bookkeeping is paid once per batch and even the small ones' arithmetic runs
//! on full vectors. Without AVX2 + FMA the images are computed one at a time, same results.
//!
//! Input: images as for [`ConfidenceSolver::compute_into`]; output: one map per image, in
//! [0, 1], row-major, same size.

use crate::{ConfidenceSolver, Error, Params};
use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;

/// The arithmetic the kernels need of one vector of factor entries, one per image.
trait Lane: Copy + Default {
    const N: usize;
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    fn lane(&self, i: usize) -> f64;
    /// self·a + b
    fn mul_add(self, a: Self, b: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn sqrt(self) -> Self;
    fn recip(self) -> Self;
    /// Every lane > 0 and finite (a usable Cholesky pivot).
    fn all_positive(&self) -> bool;
}

/// Vectors of factor entries, one f64 per image: elementwise loops over the array, each
/// of which compiles to one vector instruction inside the `#[target_feature]` entry points.
macro_rules! lane_type {
    ($(#[$m:meta])* $name:ident, $n:literal, $align:literal) => {
        $(#[$m])*
        #[derive(Clone, Copy, Default, Debug, PartialEq)]
        #[repr(C, align($align))]
        pub struct $name(pub [f64; $n]);

        impl Lane for $name {
            const N: usize = $n;
            #[inline(always)]
            fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
                $name(std::array::from_fn(f))
            }
            #[inline(always)]
            fn lane(&self, i: usize) -> f64 {
                self.0[i]
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                $name(std::array::from_fn(|i| self.0[i].mul_add(a.0[i], b.0[i])))
            }
            #[inline(always)]
            fn sub(self, b: Self) -> Self {
                $name(std::array::from_fn(|i| self.0[i] - b.0[i]))
            }
            #[inline(always)]
            fn mul(self, b: Self) -> Self {
                $name(std::array::from_fn(|i| self.0[i] * b.0[i]))
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $name(self.0.map(f64::sqrt))
            }
            #[inline(always)]
            fn recip(self) -> Self {
                $name(self.0.map(|v| 1.0 / v))
            }
            #[inline(always)]
            fn all_positive(&self) -> bool {
                self.0.iter().all(|&v| v > 0.0 && v.is_finite())
            }
        }
    };
}

lane_type!(
    /// One factor entry of four images: one 256-bit (AVX2) register.
    F64x4, 4, 32
);
lane_type!(
    /// One factor entry of eight images: one 512-bit (AVX-512) register.
    F64x8, 8, 64
);

/// Supernode amalgamation for the batch: less than the one-image solver's, since the small
/// supernodes' bookkeeping is shared by the lanes while explicit zeros cost every lane.
const BATCH_RELAX: &[(usize, f64)] = &[(8, 1.0), (32, 0.3)];

/// The factorization's fixed plan for one image size.
struct Plan {
    /// Unknowns including the bordering source node (the last index).
    n: usize,
    begin: Vec<usize>,
    end: Vec<usize>,
    /// Off-diagonal row pattern of supernode s: `rows[row_ptr[s]..row_ptr[s + 1]]`.
    row_ptr: Vec<usize>,
    rows: Vec<u32>,
    /// Start of supernode s's row-major panel (rows = its columns, then its pattern).
    val_ptr: Vec<usize>,
    /// Where each entry of the assembled matrix goes in the factor.
    a_pos: Vec<u32>,
    /// Schur-update runs of supernode s (`runs[run_ptr[s]..run_ptr[s + 1]]`): pattern rows
    /// jj0..jj1 are columns of one target supernode.
    run_ptr: Vec<usize>,
    runs: Vec<Run>,
    /// Per run: factor offset of each pattern row ii ≥ jj0 in the target's panel.
    rel: Vec<u32>,
    /// Per pattern row jj (indexed like `rows`): its column within its target's panel.
    cj: Vec<u32>,
    /// Panel row of the source node in supernode s, if it has one: that row of the factor
    /// is y = L⁻¹·b (the bordering of [`ConfidenceSolver`]).
    src_row: Vec<Option<usize>>,
}

#[derive(Clone, Copy)]
struct Run {
    jj0: usize,
    jj1: usize,
    rel: usize,
}

impl Plan {
    fn new(asm: &ConfidenceSolver) -> Result<Plan, Error> {
        let symbolic = asm.symbolic.as_ref().ok_or(Error::TooSmall { height: asm.height, width: asm.width })?;
        let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else { unreachable!("checked in new") };
        let ns = sn.n_supernodes();
        let n = asm.col_ptr.len() - 1;
        let begin: Vec<usize> = sn.supernode_begin()[..ns].to_vec();
        let end: Vec<usize> = sn.supernode_end()[..ns].to_vec();
        let rp = sn.col_ptr_for_row_idx();
        let row_ptr: Vec<usize> = rp[..=ns].to_vec();
        let rows: Vec<u32> = sn.row_idx().iter().map(|&r| r as u32).collect();
        let mut owner = vec![0usize; n];
        let mut val_ptr = Vec::with_capacity(ns + 1);
        val_ptr.push(0);
        for s in 0..ns {
            owner[begin[s]..end[s]].fill(s);
            let k = end[s] - begin[s];
            let nr = k + row_ptr[s + 1] - row_ptr[s];
            val_ptr.push(val_ptr[s] + nr * k);
        }
        let too_big = || Error::Solver("factor too large for 32-bit offsets".into());
        if val_ptr[ns] > u32::MAX as usize {
            return Err(too_big());
        }
        let pattern = |s: usize| &rows[row_ptr[s]..row_ptr[s + 1]];
        // Row position of global index r in supernode t's panel.
        let loc = |t: usize, r: usize| -> usize {
            if r < end[t] {
                r - begin[t]
            } else {
                let p = pattern(t).binary_search(&(r as u32)).expect("supernodal row in the ancestor's pattern");
                end[t] - begin[t] + p
            }
        };
        let mut a_pos = Vec::with_capacity(asm.row_idx.len());
        for (j, &s) in owner.iter().enumerate() {
            let k = end[s] - begin[s];
            for &i in &asm.row_idx[asm.col_ptr[j]..asm.col_ptr[j + 1]] {
                a_pos.push((val_ptr[s] + loc(s, i) * k + (j - begin[s])) as u32);
            }
        }
        let (mut run_ptr, mut runs, mut rel, mut cj) = (vec![0], vec![], vec![], vec![0u32; rows.len()]);
        for s in 0..ns {
            let p = pattern(s);
            let m = p.len();
            let mut jj = 0;
            while jj < m {
                let t = owner[p[jj] as usize];
                let jj0 = jj;
                while jj < m && (p[jj] as usize) < end[t] {
                    cj[row_ptr[s] + jj] = (p[jj] as usize - begin[t]) as u32;
                    jj += 1;
                }
                let kt = end[t] - begin[t];
                let off = rel.len();
                for &r in &p[jj0..] {
                    rel.push((val_ptr[t] + loc(t, r as usize) * kt) as u32);
                }
                runs.push(Run { jj0, jj1: jj, rel: off });
            }
            run_ptr.push(runs.len());
        }
        let src = n - 1;
        let src_row = (0..ns)
            .map(|s| {
                if src < end[s] && src >= begin[s] {
                    Some(src - begin[s])
                } else {
                    pattern(s).last().filter(|&&r| r as usize == src).map(|_| end[s] - begin[s] + pattern(s).len() - 1)
                }
            })
            .collect();
        Ok(Plan { n, begin, end, row_ptr, rows, val_ptr, a_pos, run_ptr, runs, rel, cj, src_row })
    }

    fn n_supernodes(&self) -> usize {
        self.begin.len()
    }
}

/// R×C lane dot products of the first `len` elements (R·C independent FMA chains).
#[inline(always)]
fn dots<L: Lane, const R: usize, const C: usize>(a: [&[L]; R], b: [&[L]; C], len: usize) -> [[L; C]; R] {
    // Slices of exactly `len` let the compiler drop the bounds checks in the loop.
    let a: [&[L]; R] = a.map(|x| &x[..len]);
    let b: [&[L]; C] = b.map(|x| &x[..len]);
    let mut acc = [[L::default(); C]; R];
    for t in 0..len {
        let bv: [L; C] = std::array::from_fn(|c| b[c][t]);
        for r in 0..R {
            let av = a[r][t];
            for c in 0..C {
                acc[r][c] = av.mul_add(bv[c], acc[r][c]);
            }
        }
    }
    acc
}

/// Numeric factorization in place (`l` holds the assembled matrix at the factor's
/// positions). Err(s): supernode s had a non-positive pivot in some lane.
#[inline(always)]
fn factor_impl<L: Lane>(p: &Plan, l: &mut [L]) -> Result<(), usize> {
    for s in 0..p.n_supernodes() {
        let (b, e) = (p.begin[s], p.end[s]);
        let k = e - b;
        let pat = &p.rows[p.row_ptr[s]..p.row_ptr[s + 1]];
        let m = pat.len();
        let nr = k + m;
        let base = p.val_ptr[s];
        let (head, tail) = l.split_at_mut(p.val_ptr[s + 1]);
        let panel = &mut head[base..];
        // Column by column: L[i][j] = (A[i][j] − L[i][..j]·L[j][..j]) / L[j][j].
        for j in 0..k {
            let rj = j * k;
            let [[d]] = dots::<L, 1, 1>([&panel[rj..]], [&panel[rj..]], j);
            let v = panel[rj + j].sub(d);
            if !v.all_positive() {
                return Err(s);
            }
            let d = v.sqrt();
            panel[rj + j] = d;
            let id = d.recip();
            let mut i = j + 1;
            while i + 8 <= nr {
                let (top, rest) = panel.split_at_mut(i * k);
                let rowj = &top[rj..rj + j];
                let rs: [&[L]; 8] = std::array::from_fn(|q| &rest[q * k..q * k + j]);
                let acc = dots::<L, 8, 1>(rs, [rowj], j);
                for q in 0..8 {
                    let x = &mut rest[q * k + j];
                    *x = x.sub(acc[q][0]).mul(id);
                }
                i += 8;
            }
            while i < nr {
                let (top, rest) = panel.split_at_mut(i * k);
                let [[acc]] = dots::<L, 1, 1>([&rest[..j]], [&top[rj..rj + j]], j);
                rest[j] = rest[j].sub(acc).mul(id);
                i += 1;
            }
        }
        // Schur update of the ancestors: A[P ii][P jj] −= L[k+ii]·L[k+jj] for ii ≥ jj, in
        // blocks of 4 rows × 3 columns (12 independent FMA chains), then scattered.
        let off = p.val_ptr[s + 1];
        let offd = &panel[k * k..nr * k];
        let cj = &p.cj[p.row_ptr[s]..p.row_ptr[s + 1]];
        for run in &p.runs[p.run_ptr[s]..p.run_ptr[s + 1]] {
            let rel = &p.rel[run.rel..run.rel + (m - run.jj0)];
            let mut jj = run.jj0;
            while jj < run.jj1 {
                let c = (run.jj1 - jj).min(3);
                // Rows jj..jj+c form the block's upper triangle; rows below it are full.
                for q in 0..c {
                    for cc in 0..=q {
                        let [[v]] = dots::<L, 1, 1>([&offd[(jj + q) * k..]], [&offd[(jj + cc) * k..]], k);
                        let x = &mut tail[rel[jj + q - run.jj0] as usize + cj[jj + cc] as usize - off];
                        *x = x.sub(v);
                    }
                }
                let mut ii = jj + c;
                macro_rules! block {
                    ($r:literal, $c:literal) => {{
                        let rs: [&[L]; $r] = std::array::from_fn(|q| &offd[(ii + q) * k..(ii + q + 1) * k]);
                        let cs: [&[L]; $c] = std::array::from_fn(|q| &offd[(jj + q) * k..(jj + q + 1) * k]);
                        let acc = dots::<L, $r, $c>(rs, cs, k);
                        for q in 0..$r {
                            let base = rel[ii + q - run.jj0] as usize - off;
                            for cc in 0..$c {
                                let x = &mut tail[base + cj[jj + cc] as usize];
                                *x = x.sub(acc[q][cc]);
                            }
                        }
                    }};
                }
                // Blocks of R rows while they fit, then single rows.
                macro_rules! blocks {
                    ($r:literal, $c:literal) => {{
                        while ii + $r <= m {
                            block!($r, $c);
                            ii += $r;
                        }
                        while ii < m {
                            block!(1, $c);
                            ii += 1;
                        }
                    }};
                }
                match c {
                    3 => blocks!(4, 3),
                    2 => blocks!(4, 2),
                    _ => blocks!(8, 1),
                }
                jj += c;
            }
        }
    }
    Ok(())
}

/// x = L⁻ᵀ·y with y the factor's source row, over the interior unknowns (the source's own
/// entry stays 0). `x` has one entry per unknown, the source included. Each panel is zeroed
/// once it has been used, while it is in cache, for the next batch (instead of a fill of
/// the whole factor before it).
#[inline(always)]
fn solve_impl<L: Lane>(p: &Plan, l: &mut [L], x: &mut [L], tmp: &mut Vec<L>) {
    let src = p.n - 1;
    x.fill(L::default());
    for s in 0..p.n_supernodes() {
        if let Some(r) = p.src_row[s] {
            let k = p.end[s] - p.begin[s];
            let row = &l[p.val_ptr[s] + r * k..p.val_ptr[s] + (r + 1) * k];
            let cols = k.min(src - p.begin[s]);
            x[p.begin[s]..p.begin[s] + cols].copy_from_slice(&row[..cols]);
        }
    }
    for s in (0..p.n_supernodes()).rev() {
        let (b, e) = (p.begin[s], p.end[s]);
        let k = e - b;
        let pat = &p.rows[p.row_ptr[s]..p.row_ptr[s + 1]];
        let panel = &l[p.val_ptr[s]..p.val_ptr[s + 1]];
        tmp.clear();
        tmp.extend_from_slice(&x[b..e]);
        for (ii, &r) in pat.iter().enumerate() {
            let xv = x[r as usize];
            let rowv = &panel[(k + ii) * k..(k + ii + 1) * k];
            for (t, &lv) in tmp.iter_mut().zip(rowv) {
                *t = t.sub(lv.mul(xv));
            }
        }
        for i in (0..k).rev() {
            if b + i == src {
                tmp[i] = L::default();
                continue;
            }
            let xi = tmp[i].mul(panel[i * k + i].recip());
            tmp[i] = xi;
            let rowv = &panel[i * k..i * k + i];
            for (t, &lv) in tmp[..i].iter_mut().zip(rowv) {
                *t = t.sub(lv.mul(xi));
            }
        }
        x[b..e].copy_from_slice(tmp);
        l[p.val_ptr[s]..p.val_ptr[s + 1]].fill(L::default());
    }
}

/// The generic kernels compiled for one instruction set: inlined into `#[target_feature]`
/// functions, the lane loops become that set's vector instructions.
macro_rules! kernels {
    ($factor:ident, $solve:ident, $lane:ty, $feat:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feat)]
        fn $factor(p: &Plan, l: &mut [$lane]) -> Result<(), usize> {
            factor_impl(p, l)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feat)]
        fn $solve(p: &Plan, l: &mut [$lane], x: &mut [$lane], tmp: &mut Vec<$lane>) {
            solve_impl(p, l, x, tmp)
        }
    };
}
kernels!(factor_avx2, solve_avx2, F64x4, "avx2,fma");
kernels!(factor_avx512, solve_avx512, F64x8, "avx512f,avx2,fma");

/// A lane type with the entry points for the instruction set it needs. A [`Work`] of it is
/// built only where `available()` holds.
trait Kernels: Lane {
    fn available() -> bool;
    fn factor(p: &Plan, l: &mut [Self]) -> Result<(), usize>;
    fn solve(p: &Plan, l: &mut [Self], x: &mut [Self], tmp: &mut Vec<Self>);
}

macro_rules! impl_kernels {
    ($lane:ty, $factor:ident, $solve:ident, $($feat:tt),+) => {
        impl Kernels for $lane {
            fn available() -> bool {
                #[cfg(target_arch = "x86_64")]
                {
                    true $(&& std::is_x86_feature_detected!($feat))+
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    false
                }
            }

            fn factor(p: &Plan, l: &mut [Self]) -> Result<(), usize> {
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                // SAFETY: only `Work<Self>` calls this, and `BatchSolver` builds one only
                // where `available()` found the features.
                unsafe {
                    $factor(p, l)
                }
                #[cfg(not(target_arch = "x86_64"))]
                factor_impl(p, l)
            }

            fn solve(p: &Plan, l: &mut [Self], x: &mut [Self], tmp: &mut Vec<Self>) {
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                // SAFETY: as in `factor`.
                unsafe {
                    $solve(p, l, x, tmp)
                }
                #[cfg(not(target_arch = "x86_64"))]
                solve_impl(p, l, x, tmp)
            }
        }
    };
}
impl_kernels!(F64x4, factor_avx2, solve_avx2, "avx2", "fma");
impl_kernels!(F64x8, factor_avx512, solve_avx512, "avx512f", "avx2", "fma");

/// The factor and solution buffers of one lane type.
struct Work<L> {
    l: Vec<L>,
    x: Vec<L>,
    tmp: Vec<L>,
    /// `l` is all zero (the last solve cleared it), so the next batch can skip the fill.
    zero: bool,
}

impl<L: Kernels> Work<L> {
    fn new(p: &Plan) -> Self {
        Work {
            l: vec![L::default(); p.val_ptr[p.n_supernodes()]],
            x: vec![L::default(); p.n],
            tmp: Vec::new(),
            zero: true,
        }
    }

    /// Factors and solves the lanes' assembled matrices; the instants after the scatter and
    /// after the factorization, or the supernode with a bad pivot.
    fn run(&mut self, p: &Plan, values: &[Vec<f64>]) -> Result<[std::time::Instant; 2], usize> {
        if !self.zero {
            self.l.fill(L::default());
        }
        let v: [&[f64]; MAX_LANES] = std::array::from_fn(|i| &values[i][..]);
        for (k, &pos) in p.a_pos.iter().enumerate() {
            self.l[pos as usize] = L::from_fn(|i| v[i][k]);
        }
        let t1 = std::time::Instant::now();
        // A failed factorization leaves `l` dirty until the next fill.
        self.zero = false;
        L::factor(p, &mut self.l)?;
        let t2 = std::time::Instant::now();
        L::solve(p, &mut self.l, &mut self.x, &mut self.tmp);
        self.zero = true;
        Ok([t1, t2])
    }
}

/// How the maps are computed on this CPU.
enum Kernel {
    /// No AVX2 + FMA: the lanes' arithmetic would be scalar, so one image at a time.
    OneAtATime,
    Avx2(Work<F64x4>),
    Avx512(Work<F64x8>),
}

/// Exact confidence maps of up to [`BatchSolver::lanes`] images at a time (see the module
/// docs).
pub struct BatchSolver {
    asm: ConfidenceSolver,
    /// None for two-row images (nothing to solve).
    plan: Option<Plan>,
    kernel: Kernel,
    /// Per lane: the assembled matrix (pattern order) of its image.
    values: Vec<Vec<f64>>,
    /// Seconds the last batch spent assembling, factoring and solving.
    pub last_phases: [f64; 3],
}

/// The most images a batch can hold on any CPU (eight f64 in a 512-bit vector).
pub const MAX_LANES: usize = F64x8::N;

/// The lane counts with a kernel on this CPU (for [`BatchSolver::use_lanes`]), widest first;
/// empty without AVX2 + FMA.
pub fn available_lanes() -> Vec<usize> {
    [(F64x8::N, F64x8::available()), (F64x4::N, F64x4::available())]
        .into_iter()
        .filter_map(|(n, ok)| ok.then_some(n))
        .collect()
}

impl BatchSolver {
    /// Prepares the solver for `height × width` images (symbolic work happens here). It
    /// batches 4 images with AVX2 + FMA, else computes one image at a time. (The 8-lane
    /// AVX-512 kernel, [`BatchSolver::use_lanes`], measured no faster per map on the
    /// project's Xeon — the factorization waits on memory, not on arithmetic — and needs
    /// twice the factor memory, so it is opt-in.)
    pub fn new(height: usize, width: usize) -> Result<Self, Error> {
        Self::with_options(height, width, crate::ordering::DEFAULT_LEAF, Some(BATCH_RELAX))
    }

    /// Full control over the symbolic phase (for tuning; see the `batch` example).
    #[doc(hidden)]
    pub fn with_options(
        height: usize,
        width: usize,
        leaf: usize,
        relax: Option<&[(usize, f64)]>,
    ) -> Result<Self, Error> {
        let asm = ConfidenceSolver::with_options(height, width, crate::Ordering::NestedDissection, leaf, relax)?;
        // Two rows have no unknowns (no plan): the one-image path fills them.
        let plan = if asm.symbolic.is_some() { Some(Plan::new(&asm)?) } else { None };
        let nnz = asm.row_idx.len();
        let mut b = BatchSolver {
            kernel: Kernel::OneAtATime,
            values: vec![vec![0.0; nnz]; MAX_LANES],
            last_phases: [0.0; 3],
            plan,
            asm,
        };
        b.use_lanes(F64x4::N);
        Ok(b)
    }

    /// Switches to the kernel of `lanes` (4: AVX2 + FMA, 8: AVX-512F) images per batch if
    /// this CPU has its instructions; whether it did.
    pub fn use_lanes(&mut self, lanes: usize) -> bool {
        let Some(plan) = &self.plan else { return false };
        let kernel = match lanes {
            4 if F64x4::available() => Kernel::Avx2(Work::new(plan)),
            8 if F64x8::available() => Kernel::Avx512(Work::new(plan)),
            _ => return false,
        };
        self.kernel = kernel;
        self.asm.l_values = Vec::new(); // the batch keeps its own factor
        true
    }

    /// Computes one image at a time from now on, as on a CPU without AVX2 (for tests).
    #[doc(hidden)]
    pub fn force_one_at_a_time(&mut self) {
        if self.vectorized() {
            self.kernel = Kernel::OneAtATime;
            let len = self.asm.symbolic.as_ref().map_or(0, |s| s.len_val());
            self.asm.l_values = vec![0.0; len];
        }
    }

    pub fn height(&self) -> usize {
        self.asm.height
    }

    pub fn width(&self) -> usize {
        self.asm.width
    }

    /// Images per batch: 4 (AVX2) or 8 (AVX-512, opt-in); without a lane kernel any count
    /// up to [`MAX_LANES`], computed one by one.
    pub fn lanes(&self) -> usize {
        match self.kernel {
            Kernel::Avx2(_) => F64x4::N,
            Kernel::OneAtATime | Kernel::Avx512(_) => F64x8::N,
        }
    }

    /// Whether the maps are computed in lanes (AVX2 + FMA found) or one at a time.
    pub fn vectorized(&self) -> bool {
        !matches!(self.kernel, Kernel::OneAtATime)
    }

    /// The kernel in use, in words (for reports).
    pub fn kernel_name(&self) -> &'static str {
        match self.kernel {
            Kernel::OneAtATime => "one at a time (no AVX2 + FMA)",
            Kernel::Avx2(_) => "AVX2, 4 images per batch",
            Kernel::Avx512(_) => "AVX-512, 8 images per batch",
        }
    }

    /// (supernodes, panel multiply-adds, Schur-update multiply-adds, scattered updates) of
    /// one factorization, per image.
    #[doc(hidden)]
    pub fn factor_stats(&self) -> (usize, f64, f64, f64) {
        let Some(p) = &self.plan else { return (0, 0.0, 0.0, 0.0) };
        let (mut panel, mut upd, mut scat) = (0.0, 0.0, 0.0);
        for s in 0..p.n_supernodes() {
            let k = (p.end[s] - p.begin[s]) as f64;
            let m = (p.row_ptr[s + 1] - p.row_ptr[s]) as f64;
            panel += (k + m) * k * k / 2.0;
            upd += m * (m + 1.0) / 2.0 * k;
            scat += m * (m + 1.0) / 2.0;
        }
        (p.n_supernodes(), panel, upd, scat)
    }

    /// Entries of the factor (per image).
    pub fn factor_nnz(&self) -> usize {
        self.plan.as_ref().map_or(0, |p| p.val_ptr[p.n_supernodes()])
    }

    /// Computes the maps of `images` (at most [`BatchSolver::lanes`], each `height × width`)
    /// into `outs`. One result per image: an image that cannot be mapped (wrong size, not
    /// finite) gets its error and leaves its output untouched; the others are computed
    /// regardless.
    pub fn compute_into<T: Copy + Into<f64>>(
        &mut self,
        images: &[&[T]],
        params: &Params,
        outs: &mut [&mut [f64]],
    ) -> Vec<Result<(), Error>> {
        let lanes = self.lanes();
        assert!(images.len() <= lanes && outs.len() == images.len(), "at most {lanes} images, one output each");
        let t0 = std::time::Instant::now();
        let Some(plan) = self.plan.as_ref().filter(|_| self.vectorized()) else {
            // No lane kernel: each image by the one-image solver, which checks it itself.
            let res = images.iter().zip(outs.iter_mut()).map(|(img, out)| self.asm.compute_into(img, params, out));
            let res = res.collect();
            self.last_phases = [t0.elapsed().as_secs_f64(), 0.0, 0.0];
            return res;
        };
        let (h, w) = (self.asm.height, self.asm.width);
        let need = h * w;
        let mut res: Vec<Result<(), Error>> = Vec::with_capacity(images.len());
        for (lane, (img, out)) in images.iter().zip(outs.iter()).enumerate() {
            let r = if img.len() != need {
                Err(Error::Size { len: img.len(), height: h, width: w, need })
            } else if out.len() != need {
                Err(Error::Size { len: out.len(), height: h, width: w, need })
            } else {
                self.asm.prepare(img, params)
            };
            if r.is_ok() {
                self.values[lane].copy_from_slice(&self.asm.values);
            }
            res.push(r);
        }
        let Some(first) = res.iter().position(|r| r.is_ok()) else { return res };
        // Lanes without a good image repeat the first good one.
        for lane in 0..lanes {
            if lane != first && res.get(lane).is_none_or(|r| r.is_err()) {
                let (a, b) = self.values.split_at_mut(lane.max(first));
                if lane < first { a[lane].copy_from_slice(&b[0]) } else { b[0].copy_from_slice(&a[first]) }
            }
        }
        let run = match &mut self.kernel {
            Kernel::Avx2(wk) => wk.run(plan, &self.values),
            Kernel::Avx512(wk) => wk.run(plan, &self.values),
            Kernel::OneAtATime => unreachable!("handled above"),
        };
        let [t1, t2] = match run {
            Ok(t) => t,
            Err(s) => {
                let e = Error::Solver(format!("batched factorization: non-positive pivot in supernode {s}"));
                return res.into_iter().map(|r| r.and(Err(e.clone()))).collect();
            }
        };
        for (lane, (r, out)) in res.iter().zip(outs.iter_mut()).enumerate() {
            if r.is_err() {
                continue;
            }
            out[..w].fill(1.0);
            out[(h - 1) * w..].fill(0.0);
            let dst = out[w..(h - 1) * w].iter_mut().zip(&self.asm.perm);
            match &self.kernel {
                Kernel::Avx2(wk) => dst.for_each(|(o, &p)| *o = wk.x[p].lane(lane)),
                Kernel::Avx512(wk) => dst.for_each(|(o, &p)| *o = wk.x[p].lane(lane)),
                Kernel::OneAtATime => unreachable!("handled above"),
            }
        }
        self.last_phases = [(t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64(), t2.elapsed().as_secs_f64()];
        res
    }
}

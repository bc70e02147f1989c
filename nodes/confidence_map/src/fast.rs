//! Reduced-accuracy real-time mode: the exact map of a box-downsampled image, bilinearly
//! upsampled. Downsampling by `f` divides the unknowns by f² and the factorization work by
//! about f³. Its error against the exact map is measured, not bounded: `sononav bench
//! confidence` prints it, and the tests pin it on the real neck image.

use crate::{ConfidenceSolver, Error, Params};

/// The exact solver on an image reduced by `factor` in each direction.
pub struct FastConfidence {
    factor: usize,
    height: usize,
    width: usize,
    inner: ConfidenceSolver,
    small: Vec<f64>,
    small_map: Vec<f64>,
    /// Pixels per small cell (fixed by the sizes, so computed once).
    counts: Vec<u32>,
}

impl FastConfidence {
    /// For `height × width` images, downsampled by `factor` (≥ 1; 1 = exact).
    pub fn new(height: usize, width: usize, factor: usize) -> Result<Self, Error> {
        if factor == 0 {
            return Err(Error::Param("downsampling factor must be ≥ 1".into()));
        }
        if height < 2 || width < 1 {
            return Err(Error::TooSmall { height, width });
        }
        let (sh, sw) = (height.div_ceil(factor).max(2), width.div_ceil(factor));
        let mut counts = vec![0u32; sh * sw];
        for r in 0..height {
            for c in 0..width {
                counts[(r / factor).min(sh - 1) * sw + c / factor] += 1;
            }
        }
        Ok(FastConfidence {
            factor,
            height,
            width,
            inner: ConfidenceSolver::new(sh, sw)?,
            small: vec![0.0; sh * sw],
            small_map: vec![0.0; sh * sw],
            counts,
        })
    }

    pub fn factor(&self) -> usize {
        self.factor
    }

    /// Computes the approximate map into `out` (`height × width`). Rows 0 and H−1 are exact
    /// (1 and 0); everything is in [0, 1].
    pub fn compute_into<T: Copy + Into<f64>>(
        &mut self,
        image: &[T],
        params: &Params,
        out: &mut [f64],
    ) -> Result<(), Error> {
        let (h, w, f) = (self.height, self.width, self.factor);
        let need = h * w;
        for len in [image.len(), out.len()] {
            if len != need {
                return Err(Error::Size { len, height: h, width: w, need });
            }
        }
        let (sh, sw) = (self.inner.height(), self.inner.width());
        // Box average; the last block in each direction may be partial.
        self.small.fill(0.0);
        for r in 0..h {
            let sr = (r / f).min(sh - 1);
            for c in 0..w {
                let v: f64 = image[r * w + c].into();
                if !v.is_finite() {
                    return Err(Error::NotFinite { index: r * w + c, row: r, col: c, value: v });
                }
                let k = sr * sw + c / f;
                self.small[k] += v;
            }
        }
        for (s, n) in self.small.iter_mut().zip(&self.counts) {
            *s /= (*n).max(1) as f64;
        }
        self.inner.compute_into(&self.small, params, &mut self.small_map)?;
        // Bilinear upsampling; small row 0 and the last small row map to image rows 0 and H−1.
        let ry = if h > 1 { (sh - 1) as f64 / (h - 1) as f64 } else { 0.0 };
        for r in 0..h {
            let y = r as f64 * ry;
            let y0 = (y.floor() as usize).min(sh - 1);
            let y1 = (y0 + 1).min(sh - 1);
            let ty = y - y0 as f64;
            for c in 0..w {
                let x = ((c as f64 + 0.5) / f as f64 - 0.5).clamp(0.0, (sw - 1) as f64);
                let x0 = x.floor() as usize;
                let x1 = (x0 + 1).min(sw - 1);
                let tx = x - x0 as f64;
                let m = &self.small_map;
                let top = m[y0 * sw + x0] * (1.0 - tx) + m[y0 * sw + x1] * tx;
                let bot = m[y1 * sw + x0] * (1.0 - tx) + m[y1 * sw + x1] * tx;
                out[r * w + c] = (top * (1.0 - ty) + bot * ty).clamp(0.0, 1.0);
            }
        }
        out[..w].fill(1.0);
        out[(h - 1) * w..].fill(0.0);
        Ok(())
    }
}

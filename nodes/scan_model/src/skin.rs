//! The skin surface z = f(x, y) as a height map on a regular x–y grid (metres). Extracting it
//! from a volume is `sononav_volume::skin`'s work; this is the surface the probe follows.

/// A height map on a regular x–y grid (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SkinMap {
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major (x fastest), metres.
    pub heights: Vec<f64>,
}

impl SkinMap {
    /// The (x, y) domain: [xmin, xmax] × [ymin, ymax].
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        ([self.x0, self.x0 + (self.nx - 1) as f64 * self.dx], [self.y0, self.y0 + (self.ny - 1) as f64 * self.dy])
    }

    /// Clamps (x, y) into the domain.
    pub fn clamp(&self, x: f64, y: f64) -> (f64, f64) {
        let (bx, by) = self.bounds();
        (x.clamp(bx[0], bx[1]), y.clamp(by[0], by[1]))
    }

    /// Skin height at (x, y) (bilinear; clamped at the domain edge).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.x0) / self.dx).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.y0) / self.dy).clamp(0.0, (self.ny - 1) as f64);
        let (i, j) = ((fx as usize).min(self.nx.saturating_sub(2)), (fy as usize).min(self.ny.saturating_sub(2)));
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let g = |i: usize, j: usize| self.heights[i.min(self.nx - 1) + self.nx * j.min(self.ny - 1)];
        let a = g(i, j) + tx * (g(i + 1, j) - g(i, j));
        let b = g(i, j + 1) + tx * (g(i + 1, j + 1) - g(i, j + 1));
        a + ty * (b - a)
    }
}

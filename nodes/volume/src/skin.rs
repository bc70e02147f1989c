//! The skin surface z = f(x, y) of a volume stored z-up: per column, the first voxel from
//! above whose 3×3×3-smoothed intensity exceeds a threshold, then a Gaussian-smoothed height
//! map. Heights and positions are world metres.

use crate::volume::Volume;
pub use scan_model::SkinMap;

/// The skin threshold of the phantoms (0–255 intensities), the default for any volume.
pub const DEFAULT_THRESHOLD: f64 = 40.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkinError {
    #[error("volume axes must be aligned with world x, y, z (got {0:?}); resample it first")]
    NotAxisAligned([[f64; 3]; 3]),
    #[error("no voxel exceeds the skin threshold {0}: the volume is empty at this threshold")]
    NoSkin(f64),
}

/// Extracts the skin of `volume` (threshold on 0–255 intensities; smoothing σ in metres).
pub fn extract(volume: &Volume, threshold: f64, sigma_m: f64) -> Result<SkinMap, SkinError> {
    let ax = volume.axes;
    let aligned = (ax[0][0] - 1.0).abs() < 1e-6 && (ax[1][1] - 1.0).abs() < 1e-6 && (ax[2][2].abs() - 1.0).abs() < 1e-6;
    if !aligned {
        return Err(SkinError::NotAxisAligned(ax));
    }
    let v = volume.to_u8();
    let [nx, ny, nz] = volume.dims;
    let at = |i: usize, j: usize, k: usize| v[i + nx * (j + ny * k)] as u32;
    // Scan from the top in world z: k descending when axis 2 points up.
    let up = ax[2][2] > 0.0;
    let mut h = vec![f64::NAN; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            for step in 0..nz {
                let k = if up { nz - 1 - step } else { step };
                let mut sum = 0;
                let mut cnt = 0;
                for kk in k.saturating_sub(1)..=(k + 1).min(nz - 1) {
                    for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
                        for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
                            sum += at(ii, jj, kk);
                            cnt += 1;
                        }
                    }
                }
                if sum as f64 / cnt as f64 > threshold {
                    h[i + nx * j] = volume.world_from_index([i as f64, j as f64, k as f64])[2] / 1000.0;
                    break;
                }
            }
        }
    }
    // Columns without skin take the lowest skin height found (the table edge).
    let lowest = h.iter().copied().filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    if !lowest.is_finite() {
        return Err(SkinError::NoSkin(threshold));
    }
    for x in &mut h {
        if !x.is_finite() {
            *x = lowest;
        }
    }
    let (dx, dy) = (volume.spacing[0] / 1000.0, volume.spacing[1] / 1000.0);
    let heights = gaussian_2d(&h, nx, ny, sigma_m / dx, sigma_m / dy);
    let o = volume.world_from_index([0.0, 0.0, 0.0]);
    Ok(SkinMap { x0: o[0] / 1000.0, y0: o[1] / 1000.0, dx, dy, nx, ny, heights })
}

fn gaussian_1d(sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let s: f64 = k.iter().sum();
    k.into_iter().map(|x| x / s).collect()
}

/// Separable Gaussian with edge clamping.
fn gaussian_2d(h: &[f64], nx: usize, ny: usize, sx: f64, sy: f64) -> Vec<f64> {
    let (kx, ky) = (gaussian_1d(sx), gaussian_1d(sy));
    let (rx, ry) = ((kx.len() / 2) as i64, (ky.len() / 2) as i64);
    let mut tmp = vec![0.0; h.len()];
    for j in 0..ny {
        for i in 0..nx {
            tmp[i + nx * j] = kx
                .iter()
                .enumerate()
                .map(|(t, w)| w * h[(i as i64 + t as i64 - rx).clamp(0, nx as i64 - 1) as usize + nx * j])
                .sum();
        }
    }
    let mut out = vec![0.0; h.len()];
    for j in 0..ny {
        for i in 0..nx {
            out[i + nx * j] = ky
                .iter()
                .enumerate()
                .map(|(t, w)| w * tmp[i + nx * (j as i64 + t as i64 - ry).clamp(0, ny as i64 - 1) as usize])
                .sum();
        }
    }
    out
}

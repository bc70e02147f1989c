//! Image statistics that tell a B-mode image from a drawing: speckle contrast and
//! autocorrelation half-widths in soft tissue, the darkness and texture of acoustic shadows,
//! the share of exact zeros below the skin and the mean intensity against depth.
//!
//! Inputs: an 8-bit image (row = depth), its pixel size (mm), optionally the mask of pixels
//! that carry data (a sector). Output: [`ImageStats`], lengths in mm, ratios unitless.
//!
//! Definitions (the realism report's): the skin is, per column, the first data row whose value
//! reaches [`SKIN_LEVEL`]; the tissue just below the skin is the band 2–10 mm below it; shadow
//! pixels lie deeper than that band and their 9×9 mean is below 25 % of the band's mean.

use serde::Serialize;

pub const SKIN_LEVEL: u8 = 20;
const BAND_MM: [f64; 2] = [2.0, 10.0];

#[derive(Debug, Clone, Default, Serialize)]
pub struct ImageStats {
    /// Median over 3 × 3 mm windows of the band of std / mean.
    pub speckle_contrast: f64,
    /// Lags (mm) where the autocorrelation of the band falls to 0.5, along the beam and across.
    pub acf_axial_mm: f64,
    pub acf_lateral_mm: f64,
    /// Mean of the tissue band (0–255).
    pub tissue_mean: f64,
    /// Share of the data below the band that is shadow.
    pub shadow_fraction: f64,
    /// Shadow mean / tissue mean, shadow std / mean, share of the most frequent grey level.
    pub shadow_mean_rel: f64,
    pub shadow_cv: f64,
    pub shadow_mode_share: f64,
    /// Share of exact zeros among data pixels below the skin.
    pub zero_share: f64,
    /// Mean intensity per 5 mm of depth below the skin.
    pub depth_profile: Vec<f64>,
}

/// Statistics of one image whose pixels are `pixel_mm` = [across (columns), along the beam
/// (rows)] mm. Errors when there is no skin or no tissue band.
pub fn image_stats(
    img: &[u8],
    w: usize,
    h: usize,
    pixel_mm: [f64; 2],
    mask: Option<&[bool]>,
) -> Result<ImageStats, crate::SimError> {
    if img.len() != w * h || mask.is_some_and(|m| m.len() != w * h) || w < 8 || h < 8 {
        return Err(crate::SimError::Image(format!("image of {} bytes is not {w}×{h} (at least 8×8)", img.len())));
    }
    if !pixel_mm.iter().all(|p| p.is_finite() && *p > 0.0) {
        return Err(crate::SimError::Image(format!("pixel size {pixel_mm:?} mm must be positive")));
    }
    let [lat_mm, ax_mm] = pixel_mm;
    let data = |n: usize| mask.is_none_or(|m| m[n]);
    let px = |mm: f64| (mm / ax_mm).round() as usize;
    let pxl = |mm: f64| (mm / lat_mm).round() as usize;
    let skin: Vec<Option<usize>> =
        (0..w).map(|c| (0..h).find(|&r| data(r * w + c) && img[r * w + c] >= SKIN_LEVEL)).collect();
    let in_band = |r: usize, c: usize| {
        skin[c].is_some_and(|s| r >= s + px(BAND_MM[0]) && r < s + px(BAND_MM[1])) && data(r * w + c)
    };
    let (mut sum, mut cnt) = (0.0, 0usize);
    for r in 0..h {
        for c in 0..w {
            if in_band(r, c) {
                sum += img[r * w + c] as f64;
                cnt += 1;
            }
        }
    }
    if cnt < 64 {
        return Err(crate::SimError::Image("no soft-tissue band below the skin".into()));
    }
    let tissue = sum / cnt as f64;
    // Speckle contrast over 3 × 3 mm windows wholly in the band.
    let (win, winl) = (px(3.0).max(3), pxl(3.0).max(3));
    let mut contrasts = vec![];
    for r in (0..h.saturating_sub(win - 1)).step_by(win) {
        for c in (0..w.saturating_sub(winl - 1)).step_by(winl) {
            if !(r..r + win).all(|rr| (c..c + winl).all(|cc| in_band(rr, cc))) {
                continue;
            }
            let v: Vec<f64> =
                (r..r + win).flat_map(|rr| (c..c + winl).map(move |cc| img[rr * w + cc] as f64)).collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            if m > 0.0 {
                let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
                contrasts.push(sd / m);
            }
        }
    }
    contrasts.sort_by(f64::total_cmp);
    let speckle_contrast = contrasts.get(contrasts.len() / 2).copied().unwrap_or(f64::NAN);
    // Autocorrelation: mean-removed products along each axis, pairs both in the band.
    let acf = |axial: bool| {
        let (max_lag, pixel_mm) = if axial { (px(3.0).max(4), ax_mm) } else { (pxl(3.0).max(4), lat_mm) };
        let mut rho = vec![];
        for lag in 0..=max_lag {
            let (mut sxy, mut sxx, mut syy, mut sx, mut sy, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for r in 0..h {
                for c in 0..w {
                    let (r2, c2) = if axial { (r + lag, c) } else { (r, c + lag) };
                    if r2 >= h || c2 >= w || !in_band(r, c) || !in_band(r2, c2) {
                        continue;
                    }
                    let (a, b) = (img[r * w + c] as f64, img[r2 * w + c2] as f64);
                    sx += a;
                    sy += b;
                    sxx += a * a;
                    syy += b * b;
                    sxy += a * b;
                    n += 1.0;
                }
            }
            if n < 16.0 {
                break;
            }
            let cov = sxy / n - sx / n * sy / n;
            let var = ((sxx / n - (sx / n).powi(2)) * (syy / n - (sy / n).powi(2))).sqrt();
            rho.push(if var > 0.0 { cov / var } else { 0.0 });
        }
        // First crossing of 0.5, interpolated.
        for k in 1..rho.len() {
            if rho[k] < 0.5 {
                let t = (rho[k - 1] - 0.5) / (rho[k - 1] - rho[k]);
                return (k as f64 - 1.0 + t) * pixel_mm;
            }
        }
        rho.len() as f64 * pixel_mm
    };
    // Shadows: 9×9 means (summed-area table) below 25 % of the tissue, deeper than the band.
    let mut sat = vec![0u64; (w + 1) * (h + 1)];
    for r in 0..h {
        for c in 0..w {
            sat[(r + 1) * (w + 1) + c + 1] =
                img[r * w + c] as u64 + sat[r * (w + 1) + c + 1] + sat[(r + 1) * (w + 1) + c] - sat[r * (w + 1) + c];
        }
    }
    let mean9 = |r: usize, c: usize| {
        let (r0, r1, c0, c1) = (r.saturating_sub(4), (r + 5).min(h), c.saturating_sub(4), (c + 5).min(w));
        let s = sat[r1 * (w + 1) + c1] + sat[r0 * (w + 1) + c0] - sat[r0 * (w + 1) + c1] - sat[r1 * (w + 1) + c0];
        s as f64 / ((r1 - r0) * (c1 - c0)) as f64
    };
    let mut hist = [0usize; 256];
    let (mut deep, mut zeros, mut below) = (0usize, 0usize, 0usize);
    let mut profile: Vec<(f64, usize)> = vec![];
    for r in 0..h {
        for c in 0..w {
            let n = r * w + c;
            let Some(s) = skin[c] else { continue };
            if !data(n) || r < s {
                continue;
            }
            below += 1;
            zeros += (img[n] == 0) as usize;
            let bin = ((r - s) as f64 * ax_mm / 5.0) as usize;
            if profile.len() <= bin {
                profile.resize(bin + 1, (0.0, 0));
            }
            profile[bin].0 += img[n] as f64;
            profile[bin].1 += 1;
            if r >= s + px(BAND_MM[1]) {
                deep += 1;
                if mean9(r, c) < 0.25 * tissue {
                    hist[img[n] as usize] += 1;
                }
            }
        }
    }
    let ns: usize = hist.iter().sum();
    let (shadow_mean_rel, shadow_cv, shadow_mode_share) = if ns > 0 {
        let m = hist.iter().enumerate().map(|(v, k)| v as f64 * *k as f64).sum::<f64>() / ns as f64;
        let var = hist.iter().enumerate().map(|(v, k)| (v as f64 - m).powi(2) * *k as f64).sum::<f64>() / ns as f64;
        let mode = *hist.iter().max().unwrap_or(&0);
        (m / tissue, if m > 0.0 { var.sqrt() / m } else { 0.0 }, mode as f64 / ns as f64)
    } else {
        (f64::NAN, f64::NAN, f64::NAN)
    };
    Ok(ImageStats {
        speckle_contrast,
        acf_axial_mm: acf(true),
        acf_lateral_mm: acf(false),
        tissue_mean: tissue,
        shadow_fraction: if deep > 0 { ns as f64 / deep as f64 } else { 0.0 },
        shadow_mean_rel,
        shadow_cv,
        shadow_mode_share,
        zero_share: if below > 0 { zeros as f64 / below as f64 } else { 0.0 },
        depth_profile: profile.iter().map(|(s, n)| if *n > 0 { s / *n as f64 } else { f64::NAN }).collect(),
    })
}

/// The data of a frame grabbed with black borders: every pixel of a column that has any
/// non-zero pixel.
pub fn column_mask(img: &[u8], w: usize, h: usize) -> Vec<bool> {
    let cols: Vec<bool> = (0..w).map(|c| (0..h).any(|r| img[r * w + c] > 0)).collect();
    (0..w * h).map(|n| cols[n % w]).collect()
}

/// The median of each statistic over several images (NaNs skipped).
pub fn median_stats(all: &[ImageStats]) -> ImageStats {
    let med = |f: &dyn Fn(&ImageStats) -> f64| {
        let mut v: Vec<f64> = all.iter().map(f).filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let bins = all.iter().map(|s| s.depth_profile.len()).max().unwrap_or(0);
    ImageStats {
        speckle_contrast: med(&|s| s.speckle_contrast),
        acf_axial_mm: med(&|s| s.acf_axial_mm),
        acf_lateral_mm: med(&|s| s.acf_lateral_mm),
        tissue_mean: med(&|s| s.tissue_mean),
        shadow_fraction: med(&|s| s.shadow_fraction),
        shadow_mean_rel: med(&|s| s.shadow_mean_rel),
        shadow_cv: med(&|s| s.shadow_cv),
        shadow_mode_share: med(&|s| s.shadow_mode_share),
        zero_share: med(&|s| s.zero_share),
        depth_profile: (0..bins).map(|b| med(&|s| s.depth_profile.get(b).copied().unwrap_or(f64::NAN))).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_fill_shadow_and_white_noise_read_as_such() {
        // Skin at row 2, tissue of uniform noise to row 40, then a flat 2 under half the columns.
        let (w, h) = (60, 80);
        let mut img = vec![0u8; w * h];
        let mut s = 1u64;
        for r in 2..h {
            for c in 0..w {
                s = crate::noise::mix(s);
                img[r * w + c] = if r > 40 && c < 30 { 2 } else { 60 + (s % 80) as u8 };
            }
        }
        let st = image_stats(&img, w, h, [0.5; 2], None).unwrap();
        assert!((st.tissue_mean - 99.5).abs() < 4.0, "{st:?}");
        assert!(st.acf_axial_mm < 0.5 && st.acf_lateral_mm < 0.5, "white noise decorrelates within a pixel: {st:?}");
        assert!(st.shadow_mode_share > 0.99 && st.shadow_mean_rel < 0.03, "{st:?}");
        assert_eq!(st.zero_share, 0.0);
        assert!(image_stats(&img[1..], w, h, [0.5; 2], None).is_err());
        assert!(image_stats(&img, w, h, [f64::NAN, 0.5], None).is_err());
    }
}

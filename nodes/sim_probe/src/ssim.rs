//! SSIM (Wang et al. 2004) as DESIGN.md §3 fixes it: 11×11 Gaussian window, σ = 1.5,
//! K1 = 0.01, K2 = 0.03, data range 255, mean over the window positions that fit the image.

const R: usize = 5;

fn kernel() -> [f64; 2 * R + 1] {
    let mut k = [0.0; 2 * R + 1];
    for (i, v) in k.iter_mut().enumerate() {
        let d = i as f64 - R as f64;
        *v = (-d * d / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = k.iter().sum();
    k.map(|v| v / s)
}

/// Valid-mode separable Gaussian filtering of a `w × h` image: (w − 10) × (h − 10) output.
fn filter(img: &[f64], w: usize, h: usize, k: &[f64; 2 * R + 1]) -> Vec<f64> {
    let (ow, oh) = (w - 2 * R, h - 2 * R);
    let mut tmp = vec![0.0; ow * h];
    for y in 0..h {
        let row = &img[y * w..(y + 1) * w];
        for x in 0..ow {
            tmp[y * ow + x] = k.iter().zip(&row[x..x + 2 * R + 1]).map(|(a, b)| a * b).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            out[y * ow + x] = (0..2 * R + 1).map(|t| k[t] * tmp[(y + t) * ow + x]).sum();
        }
    }
    out
}

/// Mean SSIM of two 8-bit images of `w × h` (both at least 11×11).
pub fn ssim(a: &[u8], b: &[u8], w: usize, h: usize) -> f64 {
    assert!(a.len() == w * h && b.len() == w * h, "images must both be w × h");
    assert!(w > 2 * R && h > 2 * R, "SSIM needs images of at least 11×11");
    let k = kernel();
    let fa: Vec<f64> = a.iter().map(|&v| v as f64).collect();
    let fb: Vec<f64> = b.iter().map(|&v| v as f64).collect();
    let prod = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).collect::<Vec<_>>();
    let (ma, mb) = (filter(&fa, w, h, &k), filter(&fb, w, h, &k));
    let (saa, sbb, sab) =
        (filter(&prod(&fa, &fa), w, h, &k), filter(&prod(&fb, &fb), w, h, &k), filter(&prod(&fa, &fb), w, h, &k));
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let n = ma.len();
    let mut total = 0.0;
    for i in 0..n {
        let (mx, my) = (ma[i], mb[i]);
        let (vx, vy, cxy) = (saa[i] - mx * mx, sbb[i] - my * my, sab[i] - mx * my);
        total += ((2.0 * mx * my + c1) * (2.0 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
    }
    total / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_score_one_and_constants_match_the_closed_form() {
        let a: Vec<u8> = (0..40 * 30).map(|i| (i * 37 % 251) as u8).collect();
        assert!((ssim(&a, &a, 40, 30) - 1.0).abs() < 1e-12);
        // Constant images: only the luminance term differs from 1.
        let (x, y) = (100.0f64, 150.0f64);
        let c1 = (0.01f64 * 255.0).powi(2);
        let want = (2.0 * x * y + c1) / (x * x + y * y + c1);
        let got = ssim(&[100; 400], &[150; 400], 20, 20);
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }

    #[test]
    fn inverted_structure_scores_below_zero() {
        let a: Vec<u8> = (0..32 * 32).map(|i| if (i / 4) % 2 == 0 { 200 } else { 50 }).collect();
        let b: Vec<u8> = a.iter().map(|&v| 250 - v).collect();
        assert!(ssim(&a, &b, 32, 32) < 0.0);
    }
}

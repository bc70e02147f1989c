//! Multi-scale fusion (MSF, DESIGN.md §7): the image at 100 %, 75 % and 50 % around its
//! centre, each resized to the model's input size, as 3 channels in [0, 1].
//!
//! Resizing is bilinear with pixel-centre alignment (`align_corners = false`): output pixel
//! (r, c) of an `out × out` image samples the source at
//! `(H/2 + (r + ½ − out/2)·s·H/out − ½, W/2 + (c + ½ − out/2)·s·W/out − ½)` for scale s,
//! clamped at the border.

/// The three crop scales.
pub const SCALES: [f64; 3] = [1.0, 0.75, 0.5];

/// Bilinear sample of a crop at `scale` around the centre, resized to `out × out` (values 0–1).
pub fn crop_resize(img: &[u8], w: usize, h: usize, scale: f64, out: usize, dst: &mut [f32]) {
    crop_resize_at(img, w, h, [0.0, 0.0], scale, out, dst)
}

/// Like [`crop_resize`] around the centre moved by `shift` = (rows, columns) source pixels.
pub fn crop_resize_at(img: &[u8], w: usize, h: usize, shift: [f64; 2], scale: f64, out: usize, dst: &mut [f32]) {
    assert_eq!(img.len(), w * h, "image must be w × h");
    assert_eq!(dst.len(), out * out, "destination must be out × out");
    let (sy, sx) = (scale * h as f64 / out as f64, scale * w as f64 / out as f64);
    let (cy, cx) = (h as f64 / 2.0 + shift[0], w as f64 / 2.0 + shift[1]);
    // Per-column source positions are the same for every row.
    let cols: Vec<(usize, usize, f32)> = (0..out)
        .map(|c| {
            let x = (cx + (c as f64 + 0.5 - out as f64 / 2.0) * sx - 0.5).clamp(0.0, (w - 1) as f64);
            let x0 = x.floor() as usize;
            (x0, (x0 + 1).min(w - 1), (x - x0 as f64) as f32)
        })
        .collect();
    for r in 0..out {
        let y = (cy + (r as f64 + 0.5 - out as f64 / 2.0) * sy - 0.5).clamp(0.0, (h - 1) as f64);
        let y0 = y.floor() as usize;
        let (y1, ty) = ((y0 + 1).min(h - 1), (y - y0 as f64) as f32);
        let (a, b) = (&img[y0 * w..(y0 + 1) * w], &img[y1 * w..(y1 + 1) * w]);
        for (d, &(x0, x1, tx)) in dst[r * out..(r + 1) * out].iter_mut().zip(&cols) {
            let top = a[x0] as f32 + tx * (a[x1] as f32 - a[x0] as f32);
            let bot = b[x0] as f32 + tx * (b[x1] as f32 - b[x0] as f32);
            *d = (top + ty * (bot - top)) / 255.0;
        }
    }
}

/// The model input of one image: 3 × out × out. With `msf` the channels are the three scales,
/// without it the full image thrice (same network, for the ablation).
pub fn input(img: &[u8], w: usize, h: usize, out: usize, msf: bool, dst: &mut [f32]) {
    input_jittered(img, w, h, out, msf, [0.0, 0.0], 1.0, dst)
}

/// [`input`] with the crop centre moved by `shift` (source pixels) and every crop scaled by
/// `zoom`: the training augmentation for probe offsets and anatomy size across subjects.
#[allow(clippy::too_many_arguments)]
pub fn input_jittered(
    img: &[u8],
    w: usize,
    h: usize,
    out: usize,
    msf: bool,
    shift: [f64; 2],
    zoom: f64,
    dst: &mut [f32],
) {
    assert_eq!(dst.len(), 3 * out * out, "destination must be 3 × out × out");
    let n = out * out;
    if msf {
        for (k, s) in SCALES.iter().enumerate() {
            crop_resize_at(img, w, h, shift, s * zoom, out, &mut dst[k * n..(k + 1) * n]);
        }
    } else {
        crop_resize_at(img, w, h, shift, zoom, out, &mut dst[..n]);
        let (first, rest) = dst.split_at_mut(n);
        rest[..n].copy_from_slice(first);
        rest[n..].copy_from_slice(first);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made 8×8 image: value = 10·row + col.
    fn ramp() -> Vec<u8> {
        (0..8).flat_map(|r| (0..8).map(move |c| (10 * r + c) as u8)).collect()
    }

    #[test]
    fn full_scale_at_full_size_is_the_image() {
        let img = ramp();
        let mut d = vec![0.0; 64];
        crop_resize(&img, 8, 8, 1.0, 8, &mut d);
        for (a, b) in d.iter().zip(&img) {
            assert!((a * 255.0 - *b as f32).abs() < 1e-4);
        }
    }

    #[test]
    fn half_scale_is_the_central_4x4_upsampled() {
        // Scale ½ of 8×8 at 8×8: source positions 2 + (k + ½)/2 − ½ = 1.75 + k/2, k = 0…7.
        let img = ramp();
        let mut d = vec![0.0; 64];
        crop_resize(&img, 8, 8, 0.5, 8, &mut d);
        for r in 0..8 {
            for c in 0..8 {
                let (y, x) = (1.75 + r as f32 / 2.0, 1.75 + c as f32 / 2.0);
                // The ramp is linear, so bilinear interpolation is exact.
                let want = (10.0 * y + x) / 255.0;
                assert!((d[r * 8 + c] - want).abs() < 1e-6, "({r},{c}) {} vs {want}", d[r * 8 + c]);
            }
        }
    }

    #[test]
    fn msf_channels_zoom_on_the_centre_of_a_hand_made_image() {
        // A 150×150 black image with a bright centre square of 40×40: the square fills
        // 40/150, 40/112.5 and 40/75 of the three channels.
        let mut img = vec![0u8; 150 * 150];
        for r in 55..95 {
            for c in 55..95 {
                img[r * 150 + c] = 255;
            }
        }
        let mut d = vec![0.0; 3 * 150 * 150];
        input(&img, 150, 150, 150, true, &mut d);
        let n = 150 * 150;
        let bright = |k: usize| d[k * n..(k + 1) * n].iter().filter(|&&v| v > 0.5).count() as f64 / n as f64;
        for (k, s) in SCALES.iter().enumerate() {
            let want = (40.0 / (150.0 * s)).powi(2);
            assert!((bright(k) - want).abs() < 0.01, "channel {k}: {} vs {want}", bright(k));
        }
        let mut one = vec![0.0; 3 * 75 * 75];
        input(&img, 150, 150, 75, false, &mut one);
        assert_eq!(&one[..75 * 75], &one[75 * 75..2 * 75 * 75]);
        assert_eq!(&one[..75 * 75], &one[2 * 75 * 75..]);
    }
}

//! Frames to the policy's image: the first slice of an IMAGE (or a relayed frame) → crop →
//! mono8 → resampled (bilinear, pixel centres aligned) to `out_size` × `out_size` at
//! `out_spacing_mm`, the crop's top edge (the transducer face) at the top and its centre column
//! at the centre. Pixels beyond the crop are 0, like the imaging model's "outside".

use crate::igtl::{Image, Scalar};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProcessError {
    #[error("crop {0:?} is empty or outside the {1}×{2} image")]
    Crop([f64; 4], usize, usize),
    #[error("pixel spacing {0:?} mm must be positive and finite")]
    Spacing([f64; 2]),
    #[error("{0}×{1} frame with {2} bytes (expected {3})")]
    Size(usize, usize, usize, usize),
}

/// A crop: top, left, height, width, in pixels or in mm from the image's top-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Crop {
    Pixels([usize; 4]),
    Mm([f64; 4]),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub crop: Option<Crop>,
    pub out_size: usize,
    pub out_spacing_mm: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params { crop: None, out_size: 150, out_spacing_mm: 0.5 }
    }
}

/// A 2-D grey frame as f64 with its pixel spacing (mm, x then y).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub spacing: [f64; 2],
    pub pixels: Vec<f64>,
    /// Values map to mono8 as (v − lo) · 255 / (hi − lo), clamped.
    pub range: (f64, f64),
}

impl Frame {
    /// The first slice and first component of an IMAGE. uint8 keeps its values; other
    /// integer types map their full range; floats map the frame's own min–max.
    pub fn from_igtl(img: &Image) -> Frame {
        let (w, h) = (img.sub_size[0] as usize, img.sub_size[1] as usize);
        let pixels: Vec<f64> = (0..w * h).map(|i| img.value(i)).collect();
        let range = match img.scalar {
            Scalar::U8 => (0.0, 255.0),
            Scalar::I8 => (-128.0, 127.0),
            Scalar::U16 => (0.0, 65535.0),
            Scalar::I16 => (-32768.0, 32767.0),
            Scalar::U32 => (0.0, u32::MAX as f64),
            Scalar::I32 => (i32::MIN as f64, i32::MAX as f64),
            Scalar::F32 | Scalar::F64 => {
                let lo = pixels.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
                let hi = pixels.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
                if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) }
            }
        };
        let s = img.spacing();
        Frame { width: w, height: h, spacing: [s[0], s[1]], pixels, range }
    }

    /// A mono8 frame (e.g. relayed from a frame grabber).
    pub fn from_mono8(data: &[u8], width: usize, height: usize, spacing: [f64; 2]) -> Result<Frame, ProcessError> {
        if data.len() != width * height {
            return Err(ProcessError::Size(width, height, data.len(), width * height));
        }
        Ok(Frame { width, height, spacing, pixels: data.iter().map(|&v| v as f64).collect(), range: (0.0, 255.0) })
    }
}

/// The policy's image of `f`.
pub fn process(f: &Frame, p: &Params) -> Result<Vec<u8>, ProcessError> {
    let [sx, sy] = f.spacing;
    if !(sx > 0.0 && sy > 0.0 && sx.is_finite() && sy.is_finite()) {
        return Err(ProcessError::Spacing(f.spacing));
    }
    // Crop in pixels (fractional when given in mm).
    let (top, left, h, w) = match p.crop {
        None => (0.0, 0.0, f.height as f64, f.width as f64),
        Some(Crop::Pixels([t, l, h, w])) => (t as f64, l as f64, h as f64, w as f64),
        Some(Crop::Mm([t, l, h, w])) => (t / sy, l / sx, h / sy, w / sx),
    };
    let as_arr = [top, left, h, w];
    if !(h > 0.0 && w > 0.0 && top >= 0.0 && left >= 0.0)
        || top + h > f.height as f64 + 1e-9
        || left + w > f.width as f64 + 1e-9
    {
        return Err(ProcessError::Crop(as_arr, f.width, f.height));
    }
    let (lo, hi) = f.range;
    let scale = 255.0 / (hi - lo);
    let n = p.out_size;
    let mut out = vec![0u8; n * n];
    let centre_x = left + w / 2.0;
    for r in 0..n {
        // Output pixel centre in source pixels (continuous, pixel i spans [i, i + 1)).
        let y = top + (r as f64 + 0.5) * p.out_spacing_mm / sy;
        if y >= top + h {
            break;
        }
        for c in 0..n {
            let x = centre_x + (c as f64 + 0.5 - n as f64 / 2.0) * p.out_spacing_mm / sx;
            if x < left || x >= left + w {
                continue;
            }
            // Bilinear between pixel centres, clamped at the crop's edges.
            let fx = (x - 0.5).clamp(left, left + w - 1.0);
            let fy = (y - 0.5).clamp(top, top + h - 1.0);
            let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(f.width - 1), (y0 + 1).min(f.height - 1));
            let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
            let v = |xx: usize, yy: usize| f.pixels[yy * f.width + xx];
            let val =
                (1.0 - ay) * ((1.0 - ax) * v(x0, y0) + ax * v(x1, y0)) + ay * ((1.0 - ax) * v(x0, y1) + ax * v(x1, y1));
            out[r * n + c] = if val.is_finite() { ((val - lo) * scale).round().clamp(0.0, 255.0) as u8 } else { 0 };
        }
    }
    Ok(out)
}

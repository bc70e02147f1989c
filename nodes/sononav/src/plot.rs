//! Drawing for the CLI's figures: an RGB canvas with lines, dots and grey image panels, written
//! as PNG (grey images alone go through `sim_probe::preview::write_gray`).

use anyhow::Context;
use std::path::Path;

/// An RGB raster, white to start with; drawing outside it is clipped.
pub struct Canvas {
    pub w: usize,
    pub h: usize,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(w: usize, h: usize) -> Canvas {
        Canvas { w, h, rgb: vec![255; w * h * 3] }
    }
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.set((a.0 + t * (b.0 - a.0)).round() as i64, (a.1 + t * (b.1 - a.1)).round() as i64, c);
        }
    }
    pub fn dot(&mut self, p: (f64, f64), r: i64, c: [u8; 3]) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.set(p.0.round() as i64 + dx, p.1.round() as i64 + dy, c);
                }
            }
        }
    }
    /// A `w`×`h` grey image scaled to `side`×`side` at column `x0`.
    pub fn gray(&mut self, x0: usize, side: usize, img: &[u8], w: usize, h: usize) {
        for y in 0..side {
            for x in 0..side {
                let v = img[(y * h / side) * w + x * w / side];
                self.set((x0 + x) as i64, y as i64, [v; 3]);
            }
        }
    }

    /// Writes the raster as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> anyhow::Result<()> {
        let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.w as u32, self.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header()?.write_image_data(&self.rgb)?;
        Ok(())
    }
}

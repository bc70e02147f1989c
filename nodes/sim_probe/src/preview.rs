//! 8-bit grey PNG output for previews and figures, and side-by-side composition.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
#[error("{}: {msg}", path.display())]
pub struct PngError {
    pub path: std::path::PathBuf,
    pub msg: String,
}

/// Writes a `w × h` grey image.
pub fn write_gray(path: &Path, w: usize, h: usize, data: &[u8]) -> Result<(), PngError> {
    let err = |msg: String| PngError { path: path.to_path_buf(), msg };
    if data.len() != w * h {
        return Err(err(format!("{} bytes for a {w}×{h} image", data.len())));
    }
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(|e| err(e.to_string()))?;
    wr.write_image_data(data).map_err(|e| err(e.to_string()))?;
    wr.finish().map_err(|e| err(e.to_string()))
}

/// Tiles images (each `w × h`) into a grid of `cols` columns with a 4-px grey gutter.
pub fn tile(images: &[&[u8]], w: usize, h: usize, cols: usize) -> (usize, usize, Vec<u8>) {
    let g = 4;
    let rows = images.len().div_ceil(cols.max(1));
    let (tw, th) = (cols * w + (cols + 1) * g, rows * h + (rows + 1) * g);
    let mut out = vec![64u8; tw * th];
    for (n, img) in images.iter().enumerate() {
        let (r0, c0) = (g + (n / cols) * (h + g), g + (n % cols) * (w + g));
        for y in 0..h {
            out[(r0 + y) * tw + c0..][..w].copy_from_slice(&img[y * w..(y + 1) * w]);
        }
    }
    (tw, th, out)
}

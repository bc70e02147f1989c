//! Grey-level PNG I/O for maps and images (8/16-bit grey; RGB(A) converted to luma).

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("cannot open {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} is not a readable PNG: {reason}")]
    Decode { path: String, reason: String },
    #[error("cannot write {path}: {reason}")]
    Encode { path: String, reason: String },
}

/// A grey image, row-major, values in the file's range (0–255 or 0–65535).
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    pub height: usize,
    pub width: usize,
    pub data: Vec<f64>,
}

/// Reads a PNG as grey levels. RGB(A) is converted with ITU-R 601 luma
/// (L = 0.299 R + 0.587 G + 0.114 B, as PIL's "L" mode); alpha is ignored.
pub fn read(path: &Path) -> Result<GrayImage, PngError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| PngError::Io { path: p.clone(), source })?;
    let dec_err = |e: png::DecodingError| PngError::Decode { path: p.clone(), reason: e.to_string() };
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(dec_err)?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(dec_err)?;
    let (w, h) = (info.width as usize, info.height as usize);
    let bytes = &buf[..info.buffer_size()];
    let samples: Vec<f64> = match info.bit_depth {
        png::BitDepth::Sixteen => bytes.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]]) as f64).collect(),
        _ => bytes.iter().map(|&b| b as f64).collect(),
    };
    let ch = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => return Err(PngError::Decode { path: p, reason: "palette not expanded".into() }),
    };
    if samples.len() != w * h * ch {
        return Err(PngError::Decode { path: p, reason: "unexpected sample count".into() });
    }
    let data = samples
        .chunks_exact(ch)
        .map(|px| if ch >= 3 { 0.299 * px[0] + 0.587 * px[1] + 0.114 * px[2] } else { px[0] })
        .collect();
    Ok(GrayImage { height: h, width: w, data })
}

/// Writes values in [0, 1] as an 8-bit grey PNG (clamped, rounded).
pub fn write_unit(path: &Path, height: usize, width: usize, values: &[f64]) -> Result<(), PngError> {
    let bytes: Vec<u8> = values.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
    write_gray8(path, height, width, &bytes)
}

/// Writes 8-bit grey pixels as a PNG.
pub fn write_gray8(path: &Path, height: usize, width: usize, pixels: &[u8]) -> Result<(), PngError> {
    let p = path.display().to_string();
    let enc = |reason: String| PngError::Encode { path: p.clone(), reason };
    if pixels.len() != height * width {
        return Err(enc(format!("{} pixels for {height}x{width}", pixels.len())));
    }
    let file = std::fs::File::create(path).map_err(|source| PngError::Io { path: p.clone(), source })?;
    let mut e = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
    e.set_color(png::ColorType::Grayscale);
    e.set_depth(png::BitDepth::Eight);
    let mut w = e.write_header().map_err(|x| enc(x.to_string()))?;
    w.write_image_data(pixels).map_err(|x| enc(x.to_string()))?;
    w.finish().map_err(|x| enc(x.to_string()))
}

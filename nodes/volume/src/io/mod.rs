//! Volume files: MetaImage (.mha/.mhd, raw or zlib, PLUS `.igs.mha` sequences), NRRD
//! (.nrrd/.nhdr, raw or gzip) and NIfTI-1 (.nii/.nii.gz). Geometry is taken as stored (mm);
//! no RAS↔LPS flip is applied, so a volume written and read back in any format is the same.

pub mod metaimage;
pub mod nifti;
pub mod nrrd;

use crate::volume::{Volume, VolumeError};
use std::io::Read;
use std::path::{Path, PathBuf};

/// What is wrong with a volume file.
#[derive(Debug, thiserror::Error)]
pub enum Fault {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("header: {0}")]
    Header(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    #[error("truncated data: {what} needs {expected} bytes but the file has {got}")]
    Truncated { what: String, expected: usize, got: usize },
    #[error("corrupt compressed data: {0}")]
    Decompress(String),
    #[error("{what} declares {declared} bytes, but {compressed} compressed bytes inflate to at most {most}")]
    Inflation { what: String, declared: usize, compressed: usize, most: usize },
    #[error(transparent)]
    Volume(#[from] VolumeError),
}

/// A volume file that could not be read or written, naming the file and the fault.
#[derive(Debug, thiserror::Error)]
#[error("{}: {fault}", path.display())]
pub struct IoError {
    pub path: PathBuf,
    pub fault: Fault,
}

impl IoError {
    pub fn new(path: &Path, fault: impl Into<Fault>) -> IoError {
        IoError { path: path.to_path_buf(), fault: fault.into() }
    }
}

/// The file formats, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    MetaImage,
    Nrrd,
    Nifti,
}

impl Format {
    pub fn from_path(path: &Path) -> Option<Format> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        if name.ends_with(".mha") || name.ends_with(".mhd") {
            Some(Format::MetaImage)
        } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
            Some(Format::Nrrd)
        } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
            Some(Format::Nifti)
        } else {
            None
        }
    }
}

fn format_of(path: &Path) -> Result<Format, IoError> {
    Format::from_path(path).ok_or_else(|| {
        IoError::new(path, Fault::Unsupported("unknown extension (expected .mha .mhd .nrrd .nhdr .nii .nii.gz)".into()))
    })
}

/// Reads a volume in any supported format.
pub fn read_volume(path: &Path) -> Result<Volume, IoError> {
    match format_of(path)? {
        Format::MetaImage => metaimage::read(path).map(|m| m.volume),
        Format::Nrrd => nrrd::read(path),
        Format::Nifti => nifti::read(path),
    }
}

/// Writes a volume; `compress` selects zlib (MetaImage) or gzip (NRRD); NIfTI compresses
/// when the name ends in `.gz`.
pub fn write_volume(path: &Path, volume: &Volume, compress: bool) -> Result<(), IoError> {
    match format_of(path)? {
        Format::MetaImage => metaimage::write(path, &metaimage::MetaImage::new(volume.clone()), compress),
        Format::Nrrd => nrrd::write(path, volume, compress),
        Format::Nifti => nifti::write(path, volume),
    }
}

/// The most bytes a file's data may declare (4 GiB: a 1024³ float32 volume).
pub const MAX_DECLARED_BYTES: usize = 1 << 32;

/// The most bytes `compressed` bytes of zlib / gzip can inflate to: deflate expands at most
/// 1032× (a 258-byte match per 2 bits), plus slack for the stream's framing.
pub(crate) fn inflated_at_most(compressed: usize) -> usize {
    compressed.saturating_mul(1032).saturating_add(1024)
}

/// Inflates `data` (zlib or gzip) expecting `expected` bytes. A declared size that `data`
/// could never inflate to is refused before anything is allocated.
pub(crate) fn inflate(data: &[u8], gzip: bool, expected: usize, what: &str) -> Result<Vec<u8>, Fault> {
    let most = inflated_at_most(data.len());
    if expected > most {
        return Err(Fault::Inflation { what: what.to_string(), declared: expected, compressed: data.len(), most });
    }
    let mut out = Vec::with_capacity(expected);
    let r = if gzip {
        flate2::read::MultiGzDecoder::new(data).take(expected as u64 + 1).read_to_end(&mut out)
    } else {
        flate2::read::ZlibDecoder::new(data).take(expected as u64 + 1).read_to_end(&mut out)
    };
    match r {
        // A stream cut short decodes what it can and reports an unexpected end.
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof || out.len() < expected => {
            if out.len() < expected {
                return Err(Fault::Truncated {
                    what: format!("{what} (after decompression)"),
                    expected,
                    got: out.len(),
                });
            }
            return Err(Fault::Decompress(e.to_string()));
        }
        Err(e) => return Err(Fault::Decompress(e.to_string())),
        Ok(_) => {}
    }
    if out.len() < expected {
        return Err(Fault::Truncated { what: format!("{what} (after decompression)"), expected, got: out.len() });
    }
    out.truncate(expected);
    Ok(out)
}

pub(crate) fn deflate(data: &[u8], gzip: bool) -> Vec<u8> {
    use std::io::Write;
    let level = flate2::Compression::new(6);
    if gzip {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), level);
        e.write_all(data).expect("writing to memory");
        e.finish().expect("writing to memory")
    } else {
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), level);
        e.write_all(data).expect("writing to memory");
        e.finish().expect("writing to memory")
    }
}

pub(crate) fn parse_floats(s: &str, n: usize, key: &str) -> Result<Vec<f64>, Fault> {
    let v: Result<Vec<f64>, _> = s.split_whitespace().map(str::parse::<f64>).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(Fault::Header(format!("{key} = {s:?}: expected {n} finite numbers"))),
    }
}

pub(crate) fn parse_dims(s: &str, key: &str) -> Result<Vec<usize>, Fault> {
    let v: Result<Vec<usize>, _> = s.split_whitespace().map(str::parse::<usize>).collect();
    match v {
        Ok(v) if !v.is_empty() && v.iter().all(|&d| d > 0) => Ok(v),
        _ => Err(Fault::Header(format!("{key} = {s:?}: expected positive integers"))),
    }
}

/// dims, spacing and axes of 2-D data padded to 3-D.
pub(crate) fn pad3(dims: &[usize]) -> Result<[usize; 3], Fault> {
    match dims.len() {
        2 => Ok([dims[0], dims[1], 1]),
        3 => Ok([dims[0], dims[1], dims[2]]),
        n => Err(Fault::Unsupported(format!("{n}-dimensional data (2 or 3 expected)"))),
    }
}

pub(crate) fn checked_bytes(dims: [usize; 3], elem: usize) -> Result<usize, Fault> {
    dims.iter()
        .try_fold(elem, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n <= MAX_DECLARED_BYTES)
        .ok_or_else(|| Fault::Header(format!("dimensions {dims:?} declare more than {MAX_DECLARED_BYTES} bytes")))
}

//! NIfTI-1 single files (.nii, .nii.gz). The voxel-to-world affine comes from the sform when
//! set, else the qform, else pixdim; it is written as both (f32, as the format stores it).

use super::{Fault, IoError, checked_bytes, deflate};
use crate::volume::{ElementType, IDENTITY_AXES, Volume, Voxels};
use scan_model::geom::{Mat3, Quat};
use std::path::Path;

const HDR: usize = 348;

fn element_type(code: i16) -> Result<ElementType, Fault> {
    Ok(match code {
        2 => ElementType::U8,
        4 => ElementType::I16,
        8 => ElementType::I32,
        16 => ElementType::F32,
        64 => ElementType::F64,
        256 => ElementType::I8,
        512 => ElementType::U16,
        768 => ElementType::U32,
        other => return Err(Fault::Unsupported(format!("datatype {other}"))),
    })
}

fn code(t: ElementType) -> i16 {
    match t {
        ElementType::U8 => 2,
        ElementType::I16 => 4,
        ElementType::I32 => 8,
        ElementType::F32 => 16,
        ElementType::F64 => 64,
        ElementType::I8 => 256,
        ElementType::U16 => 512,
        ElementType::U32 => 768,
    }
}

fn gz(path: &Path) -> bool {
    path.to_string_lossy().to_ascii_lowercase().ends_with(".gz")
}

pub fn read(path: &Path) -> Result<Volume, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::new(path, e))?;
    parse(&bytes, gz(path)).map_err(|f| IoError::new(path, f))
}

struct Reader<'a> {
    b: &'a [u8],
    be: bool,
}

impl Reader<'_> {
    fn i16(&self, o: usize) -> i16 {
        let a = [self.b[o], self.b[o + 1]];
        if self.be { i16::from_be_bytes(a) } else { i16::from_le_bytes(a) }
    }
    fn f32(&self, o: usize) -> f64 {
        let a = [self.b[o], self.b[o + 1], self.b[o + 2], self.b[o + 3]];
        (if self.be { f32::from_be_bytes(a) } else { f32::from_le_bytes(a) }) as f64
    }
}

/// How many bytes (header, extensions and voxels) a NIfTI-1 header says its file holds.
fn declared_len(hdr: &[u8]) -> Result<usize, Fault> {
    let be = i32::from_le_bytes(hdr[0..4].try_into().expect("4")) != 348;
    let r = Reader { b: hdr, be };
    let ndim = r.i16(40).clamp(0, 7) as usize;
    let dims: [usize; 3] = std::array::from_fn(|a| if a < ndim { r.i16(42 + 2 * a).max(1) as usize } else { 1 });
    let elem = element_type(r.i16(70))?;
    let vox_offset = r.f32(108);
    if !(vox_offset >= HDR as f64 && vox_offset < 1e9) {
        return Err(Fault::Header(format!("vox_offset = {vox_offset}")));
    }
    Ok(vox_offset as usize + checked_bytes(dims, elem.size())?)
}

fn parse(file: &[u8], gzip: bool) -> Result<Volume, Fault> {
    let inflated;
    let bytes = if gzip {
        // The header first, then no more than it declares (and deflate can hold): a small
        // file that claims a huge volume is refused before anything large is allocated.
        use std::io::Read;
        let mut dec = flate2::read::MultiGzDecoder::new(file);
        let mut out = vec![];
        (&mut dec)
            .take(HDR as u64)
            .read_to_end(&mut out)
            .map_err(|e| Fault::Decompress(format!("{e} (file truncated?)")))?;
        if out.len() == HDR {
            let need = declared_len(&out)?;
            let most = super::inflated_at_most(file.len());
            if need > most {
                let what = "the NIfTI-1 header".to_string();
                return Err(Fault::Inflation { what, declared: need, compressed: file.len(), most });
            }
            out.reserve(need - HDR);
            (&mut dec).take((need - HDR) as u64).read_to_end(&mut out).map_err(|e| Fault::Decompress(e.to_string()))?;
            // Read on to the stream's end (bounded), so its CRC and length are checked: a cut
            // trailer is damage even when the voxels are all there.
            std::io::copy(&mut (&mut dec).take(1 << 20), &mut std::io::sink())
                .map_err(|e| Fault::Decompress(format!("{e} (file truncated?)")))?;
        }
        inflated = out;
        &inflated[..]
    } else {
        file
    };
    if bytes.len() < HDR {
        return Err(Fault::Truncated { what: "the NIfTI-1 header".into(), expected: HDR, got: bytes.len() });
    }
    let be = match (
        i32::from_le_bytes(bytes[0..4].try_into().expect("4")),
        i32::from_be_bytes(bytes[0..4].try_into().expect("4")),
    ) {
        (348, _) => false,
        (_, 348) => true,
        _ => return Err(Fault::Header("sizeof_hdr is not 348 (not a NIfTI-1 file)".into())),
    };
    let r = Reader { b: bytes, be };
    if &bytes[344..347] != b"n+1" {
        return Err(Fault::Unsupported(
            "not a single-file NIfTI-1 (magic n+1 expected; .hdr/.img pairs are not read)".into(),
        ));
    }
    let ndim = r.i16(40);
    let trailing_ones = ndim > 3 && (4..=ndim as usize).all(|d| r.i16(40 + 2 * d) == 1);
    if !((2..=3).contains(&ndim) || trailing_ones) {
        return Err(Fault::Unsupported(format!("{ndim}-dimensional data")));
    }
    let mut dims = [1usize; 3];
    for (a, d) in dims.iter_mut().enumerate().take((ndim as usize).min(3)) {
        let v = r.i16(42 + 2 * a);
        if v <= 0 {
            return Err(Fault::Header(format!("dim[{}] = {v}", a + 1)));
        }
        *d = v as usize;
    }
    let elem = element_type(r.i16(70))?;
    let pixdim = [r.f32(80), r.f32(84), r.f32(88)];
    let vox_offset = r.f32(108);
    if vox_offset.is_nan() || vox_offset < HDR as f64 {
        return Err(Fault::Header(format!("vox_offset = {vox_offset}")));
    }
    let (slope, inter) = (r.f32(112), r.f32(116));
    let (qcode, scode) = (r.i16(252), r.i16(254));
    let mut spacing = [pixdim[0].abs(), pixdim[1].abs(), if ndim >= 3 { pixdim[2].abs() } else { 1.0 }];
    for s in &mut spacing {
        if *s == 0.0 {
            *s = 1.0;
        }
    }
    let mut axes = IDENTITY_AXES;
    let mut origin = [0.0; 3];
    if scode > 0 {
        let rows = [0, 1, 2].map(|i| [0, 1, 2, 3].map(|j| r.f32(280 + 16 * i + 4 * j)));
        for a in 0..3 {
            let col = [rows[0][a], rows[1][a], rows[2][a]];
            let n = scan_model::geom::norm(col);
            if n > 0.0 {
                spacing[a] = n;
                axes[a] = scan_model::geom::scale(col, 1.0 / n);
            }
        }
        origin = [rows[0][3], rows[1][3], rows[2][3]];
    } else if qcode > 0 {
        let (b, c, d) = (r.f32(256), r.f32(260), r.f32(264));
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let m = Quat { w: a, x: b, y: c, z: d }.to_matrix();
        let qfac = if r.f32(76) < 0.0 { -1.0 } else { 1.0 };
        for (ax, axis) in axes.iter_mut().enumerate() {
            *axis = m.col(ax);
        }
        axes[2] = scan_model::geom::scale(axes[2], qfac);
        origin = [r.f32(268), r.f32(272), r.f32(276)];
    }
    let expected = checked_bytes(dims, elem.size())?;
    let start = vox_offset as usize;
    let data = bytes.get(start..).unwrap_or(&[]);
    let what = format!("dim {}×{}×{} of datatype {}", dims[0], dims[1], dims[2], code(elem));
    if data.len() < expected {
        return Err(Fault::Truncated { what, expected, got: data.len() });
    }
    let mut voxels = elem.decode(&data[..expected], be);
    if slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope != 1.0 || inter != 0.0) {
        let n = voxels.len();
        voxels = Voxels::F32((0..n).map(|i| (voxels.get_f64(i) * slope + inter) as f32).collect());
    }
    let v = Volume { dims, spacing, origin, axes, voxels };
    v.validate()?;
    Ok(v)
}

pub fn write(path: &Path, v: &Volume) -> Result<(), IoError> {
    v.validate().map_err(|e| IoError::new(path, e))?;
    let mut h = vec![0u8; HDR + 4];
    let put_i16 = |h: &mut Vec<u8>, o: usize, x: i16| h[o..o + 2].copy_from_slice(&x.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, o: usize, x: f64| h[o..o + 4].copy_from_slice(&(x as f32).to_le_bytes());
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut h, 40, 3);
    for a in 0..3 {
        let d = i16::try_from(v.dims[a])
            .map_err(|_| IoError::new(path, Fault::Unsupported(format!("dimension {} > 32767", v.dims[a]))))?;
        put_i16(&mut h, 42 + 2 * a, d);
    }
    for a in 3..7 {
        put_i16(&mut h, 42 + 2 * a, 1);
    }
    let t = v.voxels.element_type();
    put_i16(&mut h, 70, code(t));
    put_i16(&mut h, 72, (t.size() * 8) as i16);
    // Proper rotation → qfac 1; a reflection is carried by qfac = −1 on the third axis.
    let m = Mat3::from_columns(v.axes[0], v.axes[1], v.axes[2]);
    let det = scan_model::geom::dot(v.axes[0], scan_model::geom::cross(v.axes[1], v.axes[2]));
    let qfac = if det < 0.0 { -1.0 } else { 1.0 };
    put_f32(&mut h, 76, qfac);
    for a in 0..3 {
        put_f32(&mut h, 80 + 4 * a, v.spacing[a]);
    }
    put_f32(&mut h, 108, (HDR + 4) as f64);
    put_f32(&mut h, 112, 1.0);
    h[123] = 10; // xyzt_units: mm, s
    put_i16(&mut h, 252, 1);
    put_i16(&mut h, 254, 1);
    let q = Mat3::from_columns(v.axes[0], v.axes[1], scan_model::geom::scale(v.axes[2], qfac)).to_quat();
    put_f32(&mut h, 256, q.x);
    put_f32(&mut h, 260, q.y);
    put_f32(&mut h, 264, q.z);
    for d in 0..3 {
        put_f32(&mut h, 268 + 4 * d, v.origin[d]);
        for a in 0..3 {
            put_f32(&mut h, 280 + 16 * d + 4 * a, m.0[d][a] * v.spacing[a]);
        }
        put_f32(&mut h, 280 + 16 * d + 12, v.origin[d]);
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(&v.voxels.to_le_bytes());
    let out = if gz(path) { deflate(&h, true) } else { h };
    std::fs::write(path, out).map_err(|e| IoError::new(path, e))
}

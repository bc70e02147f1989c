//! NRRD (.nrrd with the data after a blank line, .nhdr with a `data file`), raw or gzip.

use super::{Fault, IoError, checked_bytes, deflate, inflate, pad3, parse_dims};
use crate::volume::{ElementType, IDENTITY_AXES, Volume};
use std::path::Path;

fn element_type(name: &str) -> Result<ElementType, Fault> {
    Ok(match name {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => ElementType::U8,
        "signed char" | "int8" | "int8_t" => ElementType::I8,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => ElementType::U16,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => ElementType::I16,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => ElementType::U32,
        "int" | "signed int" | "int32" | "int32_t" => ElementType::I32,
        "float" => ElementType::F32,
        "double" => ElementType::F64,
        other => return Err(Fault::Unsupported(format!("type: {other}"))),
    })
}

fn element_name(t: ElementType) -> &'static str {
    match t {
        ElementType::U8 => "uint8",
        ElementType::I8 => "int8",
        ElementType::U16 => "uint16",
        ElementType::I16 => "int16",
        ElementType::U32 => "uint32",
        ElementType::I32 => "int32",
        ElementType::F32 => "float",
        ElementType::F64 => "double",
    }
}

/// `(a,b,c)` → [a, b, c].
fn parse_vector(s: &str) -> Result<[f64; 3], Fault> {
    let inner = s.trim().strip_prefix('(').and_then(|s| s.strip_suffix(')'));
    let bad = || Fault::Header(format!("vector {s:?}: expected (x,y,z)"));
    let v: Vec<f64> = inner
        .ok_or_else(bad)?
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    Ok([v[0], v[1], v[2]])
}

pub fn read(path: &Path) -> Result<Volume, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::new(path, e))?;
    parse(&bytes, path).map_err(|f| IoError::new(path, f))
}

fn parse(bytes: &[u8], path: &Path) -> Result<Volume, Fault> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(Fault::Header("missing NRRD000x magic".into()));
    }
    let mut pos = 0;
    let mut fields: Vec<(String, String)> = vec![];
    let mut first = true;
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            // A detached header may end without the blank line.
            pos = bytes.len();
            break;
        };
        let line = std::str::from_utf8(&bytes[pos..pos + nl])
            .map_err(|_| Fault::Header(format!("non-text header line at byte {pos}")))?
            .trim_end_matches('\r');
        pos += nl + 1;
        if first {
            first = false;
            continue;
        }
        if line.is_empty() {
            break;
        }
        if line.starts_with('#') || line.contains(":=") {
            continue;
        }
        let (k, v) =
            line.split_once(": ").ok_or_else(|| Fault::Header(format!("line {line:?} is not `field: value`")))?;
        fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    let get = |key: &str| fields.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
    let elem = element_type(get("type").ok_or_else(|| Fault::Header("type missing".into()))?)?;
    let ndim: usize = get("dimension")
        .ok_or_else(|| Fault::Header("dimension missing".into()))?
        .parse()
        .map_err(|_| Fault::Header("dimension".into()))?;
    let sizes = parse_dims(get("sizes").ok_or_else(|| Fault::Header("sizes missing".into()))?, "sizes")?;
    if sizes.len() != ndim {
        return Err(Fault::Header(format!("sizes has {} values but dimension = {ndim}", sizes.len())));
    }
    let dims = pad3(&sizes)?;
    let mut spacing = [1.0; 3];
    let mut axes = IDENTITY_AXES;
    if let Some(sd) = get("space directions") {
        let vs: Vec<&str> = sd.split_whitespace().collect();
        if vs.len() != ndim {
            return Err(Fault::Header(format!("space directions has {} vectors, dimension = {ndim}", vs.len())));
        }
        for (a, s) in vs.iter().enumerate() {
            if *s == "none" {
                return Err(Fault::Unsupported("a non-spatial axis (space directions: none)".into()));
            }
            let v = parse_vector(s)?;
            let n = scan_model::geom::norm(v);
            if n <= 0.0 {
                return Err(Fault::Header(format!("space direction {s} is zero")));
            }
            spacing[a] = n;
            axes[a] = [v[0] / n, v[1] / n, v[2] / n];
        }
    } else if let Some(s) = get("spacings") {
        let v = super::parse_floats(s, ndim, "spacings")?;
        spacing[..ndim].copy_from_slice(&v);
    }
    let origin = match get("space origin") {
        Some(s) => parse_vector(s)?,
        None => [0.0; 3],
    };
    let encoding = get("encoding").ok_or_else(|| Fault::Header("encoding missing".into()))?;
    let gzip = match encoding {
        "raw" => false,
        "gzip" | "gz" => true,
        other => return Err(Fault::Unsupported(format!("encoding: {other}"))),
    };
    let big_endian = get("endian") == Some("big");
    let expected = checked_bytes(dims, elem.size())?;
    let external;
    let raw: &[u8] = match get("data file").or(get("datafile")) {
        Some(name) if name.starts_with("LIST") || name.contains('%') => {
            return Err(Fault::Unsupported(format!("data file: {name} (multi-file data)")));
        }
        Some(name) => {
            let p = path.parent().unwrap_or(Path::new(".")).join(name);
            external = std::fs::read(&p).map_err(|e| Fault::Header(format!("data file {}: {e}", p.display())))?;
            &external
        }
        None => &bytes[pos..],
    };
    let skip: i64 = get("byte skip")
        .map(|s| s.parse().map_err(|_| Fault::Header(format!("byte skip: {s}"))))
        .transpose()?
        .unwrap_or(0);
    let raw = if skip == -1 && !gzip {
        &raw[raw.len().saturating_sub(expected)..]
    } else {
        raw.get(skip.max(0) as usize..).unwrap_or(&[])
    };
    let what = format!(
        "sizes {} of {}",
        sizes.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" "),
        element_name(elem)
    );
    let data = if gzip {
        inflate(raw, true, expected, &what)?
    } else {
        if raw.len() < expected {
            return Err(Fault::Truncated { what, expected, got: raw.len() });
        }
        raw[..expected].to_vec()
    };
    let volume = Volume { dims, spacing, origin, axes, voxels: elem.decode(&data, big_endian) };
    volume.validate()?;
    Ok(volume)
}

fn vector(v: [f64; 3]) -> String {
    format!("({},{},{})", v[0], v[1], v[2])
}

/// Writes `.nrrd` (attached) or `.nhdr` + `.raw`/`.raw.gz` (detached).
pub fn write(path: &Path, v: &Volume, compress: bool) -> Result<(), IoError> {
    v.validate().map_err(|e| IoError::new(path, e))?;
    let raw = v.voxels.to_le_bytes();
    let data = if compress { deflate(&raw, true) } else { raw };
    let mut h = String::from("NRRD0005\n# written by sononav\n");
    h += &format!("type: {}\ndimension: 3\nspace dimension: 3\n", element_name(v.voxels.element_type()));
    h += &format!("sizes: {} {} {}\n", v.dims[0], v.dims[1], v.dims[2]);
    let dirs: Vec<String> = (0..3).map(|a| vector(scan_model::geom::scale(v.axes[a], v.spacing[a]))).collect();
    h += &format!("space directions: {}\n", dirs.join(" "));
    h += &format!("space origin: {}\n", vector(v.origin));
    h += &format!("endian: little\nencoding: {}\n", if compress { "gzip" } else { "raw" });
    let detached = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("nhdr"));
    let mut out;
    if detached {
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "volume".into());
        let name = format!("{stem}.raw{}", if compress { ".gz" } else { "" });
        h += &format!("data file: {name}\n");
        let p = path.with_file_name(&name);
        std::fs::write(&p, &data).map_err(|e| IoError::new(&p, e))?;
        out = h.into_bytes();
    } else {
        h.push('\n');
        out = h.into_bytes();
        out.extend_from_slice(&data);
    }
    std::fs::write(path, out).map_err(|e| IoError::new(path, e))
}

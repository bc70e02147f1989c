//! MetaImage (.mha with the data after the header, .mhd with a separate data file), raw or
//! zlib-compressed, and PLUS sequence files (`.igs.mha`): a 3-D image whose last axis is the
//! frame index, with per-frame `Seq_FrameNNNN_<Name>` fields (transforms, status, timestamp).

use super::{Fault, IoError, checked_bytes, deflate, inflate, pad3, parse_dims, parse_floats};
use crate::volume::{ElementType, Volume};
use std::collections::BTreeMap;
use std::path::Path;

/// A MetaImage file: the volume and every header field not part of the geometry, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct MetaImage {
    pub volume: Volume,
    pub fields: Vec<(String, String)>,
}

/// Header keys this module writes itself.
const CORE_KEYS: &[&str] = &[
    "ObjectType",
    "NDims",
    "BinaryData",
    "BinaryDataByteOrderMSB",
    "ElementByteOrderMSB",
    "CompressedData",
    "CompressedDataSize",
    "TransformMatrix",
    "Rotation",
    "Orientation",
    "Offset",
    "Position",
    "Origin",
    "ElementSpacing",
    "ElementSize",
    "DimSize",
    "ElementType",
    "ElementNumberOfChannels",
    "HeaderSize",
    "ElementDataFile",
];

fn element_type(name: &str) -> Result<ElementType, Fault> {
    Ok(match name {
        "MET_UCHAR" => ElementType::U8,
        "MET_CHAR" => ElementType::I8,
        "MET_USHORT" => ElementType::U16,
        "MET_SHORT" => ElementType::I16,
        "MET_UINT" => ElementType::U32,
        "MET_INT" => ElementType::I32,
        "MET_FLOAT" => ElementType::F32,
        "MET_DOUBLE" => ElementType::F64,
        other => return Err(Fault::Unsupported(format!("ElementType {other}"))),
    })
}

fn element_name(t: ElementType) -> &'static str {
    match t {
        ElementType::U8 => "MET_UCHAR",
        ElementType::I8 => "MET_CHAR",
        ElementType::U16 => "MET_USHORT",
        ElementType::I16 => "MET_SHORT",
        ElementType::U32 => "MET_UINT",
        ElementType::I32 => "MET_INT",
        ElementType::F32 => "MET_FLOAT",
        ElementType::F64 => "MET_DOUBLE",
    }
}

impl MetaImage {
    pub fn new(volume: Volume) -> MetaImage {
        MetaImage { volume, fields: vec![] }
    }

    pub fn field(&self, key: &str) -> Option<&str> {
        self.fields.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

/// Reads a .mha or .mhd file.
pub fn read(path: &Path) -> Result<MetaImage, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::new(path, e))?;
    parse(&bytes, path).map_err(|f| IoError::new(path, f))
}

fn parse(bytes: &[u8], path: &Path) -> Result<MetaImage, Fault> {
    // Header: `Key = Value` lines up to and including ElementDataFile.
    let mut pos = 0;
    let mut header: Vec<(String, String)> = vec![];
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(Fault::Header("no ElementDataFile line (file truncated in the header?)".into()));
        };
        let line = std::str::from_utf8(&bytes[pos..pos + nl])
            .map_err(|_| Fault::Header(format!("non-text header line at byte {pos}")))?
            .trim_end_matches('\r');
        pos += nl + 1;
        if line.trim().is_empty() {
            continue;
        }
        let (k, v) =
            line.split_once('=').ok_or_else(|| Fault::Header(format!("line {line:?} is not `Key = Value`")))?;
        let (k, v) = (k.trim().to_string(), v.trim().to_string());
        let last = k == "ElementDataFile";
        header.push((k, v));
        if last {
            break;
        }
    }
    let get = |key: &str| header.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
    let ndims: usize = get("NDims")
        .ok_or_else(|| Fault::Header("NDims missing".into()))?
        .parse()
        .map_err(|_| Fault::Header("NDims".into()))?;
    let dim_list = parse_dims(get("DimSize").ok_or_else(|| Fault::Header("DimSize missing".into()))?, "DimSize")?;
    if dim_list.len() != ndims {
        return Err(Fault::Header(format!("DimSize has {} values but NDims = {ndims}", dim_list.len())));
    }
    let dims = pad3(&dim_list)?;
    let channels = get("ElementNumberOfChannels").unwrap_or("1");
    if channels != "1" {
        return Err(Fault::Unsupported(format!("ElementNumberOfChannels = {channels} (1 expected)")));
    }
    let elem = element_type(get("ElementType").ok_or_else(|| Fault::Header("ElementType missing".into()))?)?;
    let mut spacing = [1.0; 3];
    if let Some(s) = get("ElementSpacing").or(get("ElementSize")) {
        spacing[..ndims].copy_from_slice(&parse_floats(s, ndims, "ElementSpacing")?);
    }
    let mut origin = [0.0; 3];
    if let Some(s) = get("Offset").or(get("Position")).or(get("Origin")) {
        origin[..ndims].copy_from_slice(&parse_floats(s, ndims, "Offset")?);
    }
    let mut axes = crate::volume::IDENTITY_AXES;
    if let Some(s) = get("TransformMatrix").or(get("Rotation")).or(get("Orientation")) {
        let m = parse_floats(s, ndims * ndims, "TransformMatrix")?;
        // Consecutive groups of NDims are the index axes' directions (ITK's convention).
        for a in 0..ndims {
            for d in 0..ndims {
                axes[a][d] = m[a * ndims + d];
            }
        }
    }
    let big_endian =
        matches!(get("BinaryDataByteOrderMSB").or(get("ElementByteOrderMSB")), Some("True" | "true" | "1"));
    let compressed = matches!(get("CompressedData"), Some("True" | "true" | "1"));
    let expected = checked_bytes(dims, elem.size())?;
    let what = format!(
        "DimSize {} of {}",
        dim_list.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" "),
        element_name(elem)
    );
    let data_file = get("ElementDataFile").unwrap_or("LOCAL");
    let external;
    let raw: &[u8] = if data_file == "LOCAL" {
        &bytes[pos..]
    } else if data_file == "LIST" || data_file.contains('%') {
        return Err(Fault::Unsupported(format!("ElementDataFile = {data_file} (multi-file data)")));
    } else {
        let p = path.parent().unwrap_or(Path::new(".")).join(data_file);
        external = std::fs::read(&p).map_err(|e| Fault::Header(format!("data file {}: {e}", p.display())))?;
        &external
    };
    let raw = match get("HeaderSize") {
        Some("-1") if !compressed => &raw[raw.len().saturating_sub(expected)..],
        Some(h) => {
            let skip: usize = h.parse().map_err(|_| Fault::Header(format!("HeaderSize = {h:?}")))?;
            raw.get(skip..).unwrap_or(&[])
        }
        None => raw,
    };
    let data = if compressed {
        let n = match get("CompressedDataSize") {
            Some(s) => s.parse::<usize>().map_err(|_| Fault::Header(format!("CompressedDataSize = {s:?}")))?,
            None => raw.len(),
        };
        if raw.len() < n {
            return Err(Fault::Truncated { what: "CompressedDataSize".into(), expected: n, got: raw.len() });
        }
        inflate(&raw[..n], false, expected, &what)?
    } else {
        if raw.len() < expected {
            return Err(Fault::Truncated { what, expected, got: raw.len() });
        }
        raw[..expected].to_vec()
    };
    let voxels = elem.decode(&data, big_endian);
    let volume = Volume { dims, spacing, origin, axes, voxels };
    volume.validate()?;
    let fields = header.into_iter().filter(|(k, _)| !CORE_KEYS.contains(&k.as_str())).collect();
    Ok(MetaImage { volume, fields })
}

fn join(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(" ")
}

/// Writes `.mha` (data inline) or `.mhd` (+ a `.raw` or `.zraw` beside it).
pub fn write(path: &Path, img: &MetaImage, compress: bool) -> Result<(), IoError> {
    let v = &img.volume;
    v.validate().map_err(|e| IoError::new(path, e))?;
    let raw = v.voxels.to_le_bytes();
    let data = if compress { deflate(&raw, false) } else { raw };
    let detached = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mhd"));
    let mut h = String::new();
    let mut kv = |k: &str, val: String| h.push_str(&format!("{k} = {val}\n"));
    kv("ObjectType", "Image".into());
    kv("NDims", "3".into());
    kv("BinaryData", "True".into());
    kv("BinaryDataByteOrderMSB", "False".into());
    kv("CompressedData", if compress { "True" } else { "False" }.into());
    if compress {
        kv("CompressedDataSize", data.len().to_string());
    }
    kv("TransformMatrix", join(v.axes.iter().flatten().copied()));
    kv("Offset", join(v.origin));
    kv("ElementSpacing", join(v.spacing));
    kv("DimSize", v.dims.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" "));
    kv("ElementType", element_name(v.voxels.element_type()).into());
    for (k, val) in &img.fields {
        kv(k, val.clone());
    }
    let mut out = h.into_bytes();
    if detached {
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "volume".into());
        let data_name = format!("{stem}.{}", if compress { "zraw" } else { "raw" });
        out.extend_from_slice(format!("ElementDataFile = {data_name}\n").as_bytes());
        let data_path = path.with_file_name(&data_name);
        std::fs::write(&data_path, &data).map_err(|e| IoError::new(&data_path, e))?;
    } else {
        out.extend_from_slice(b"ElementDataFile = LOCAL\n");
        out.extend_from_slice(&data);
    }
    std::fs::write(path, out).map_err(|e| IoError::new(path, e))
}

/// A 4×4 transform of one frame (row-major, as PLUS writes it) and whether PLUS marked it OK.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTransform {
    pub matrix: [f64; 16],
    pub ok: bool,
}

/// One frame of a PLUS sequence.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    pub timestamp: Option<f64>,
    pub image_ok: bool,
    /// e.g. "ProbeToTracker" → its matrix.
    pub transforms: BTreeMap<String, FrameTransform>,
    /// Every other per-frame field, without the `Seq_FrameNNNN_` prefix.
    pub fields: BTreeMap<String, String>,
}

/// A PLUS tracked-ultrasound sequence: frames of `width × height` pixels and their fields.
#[derive(Debug, Clone)]
pub struct Sequence {
    pub image: MetaImage,
    pub frames: Vec<Frame>,
}

impl Sequence {
    pub fn read(path: &Path) -> Result<Sequence, IoError> {
        let image = read(path)?;
        Sequence::from_metaimage(image).map_err(|f| IoError::new(path, f))
    }

    pub fn from_metaimage(image: MetaImage) -> Result<Sequence, Fault> {
        let n = image.volume.dims[2];
        let mut frames = vec![Frame::default(); n];
        for (k, v) in &image.fields {
            let Some(rest) = k.strip_prefix("Seq_Frame") else { continue };
            let Some((num, name)) = rest.split_once('_') else { continue };
            let i: usize = num.parse().map_err(|_| Fault::Header(format!("{k}: bad frame number")))?;
            let f =
                frames.get_mut(i).ok_or_else(|| Fault::Header(format!("{k}: frame {i} but DimSize has {n} frames")))?;
            if let Some(t) = name.strip_suffix("TransformStatus") {
                f.transforms.entry(t.to_string()).or_insert(FrameTransform { matrix: [0.0; 16], ok: false }).ok =
                    v == "OK";
            } else if let Some(t) = name.strip_suffix("Transform") {
                let m = parse_floats(v, 16, k)?;
                let e = f.transforms.entry(t.to_string()).or_insert(FrameTransform { matrix: [0.0; 16], ok: true });
                e.matrix.copy_from_slice(&m);
            } else if name == "Timestamp" {
                f.timestamp = Some(v.parse().map_err(|_| Fault::Header(format!("{k} = {v:?}")))?);
            } else if name == "ImageStatus" {
                f.image_ok = v == "OK";
            } else {
                f.fields.insert(name.to_string(), v.clone());
            }
        }
        Ok(Sequence { image, frames })
    }

    pub fn width(&self) -> usize {
        self.image.volume.dims[0]
    }
    pub fn height(&self) -> usize {
        self.image.volume.dims[1]
    }

    /// The pixels of frame `i` as 8-bit values (row-major, `width` per row).
    pub fn frame_pixels(&self, i: usize) -> Option<Vec<u8>> {
        let n = self.width() * self.height();
        // 8-bit sequences (PLUS's usual) are sliced in place; others are converted once.
        if let crate::volume::Voxels::U8(v) = &self.image.volume.voxels {
            return v.get(i * n..(i + 1) * n).map(<[u8]>::to_vec);
        }
        let all = self.image.volume.to_u8();
        all.get(i * n..(i + 1) * n).map(<[u8]>::to_vec)
    }
}

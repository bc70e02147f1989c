//! OpenIGTLink messages (the public protocol, openigtlink.org): the 58-byte header, CRC-64
//! (ECMA-182) of the body, and IMAGE bodies for header versions 1 and 2 (version 2 adds the
//! extended header and key/value metadata). Big-endian on the wire. Other message types are
//! read whole and returned undecoded.

use std::io::Read;

pub const HEADER_LEN: usize = 58;
const IMAGE_HEADER_LEN: usize = 72;
const EXT_HEADER_MIN: usize = 12;
/// Bodies above this are refused (a corrupt size field must not allocate gigabytes).
pub const MAX_BODY: u64 = 256 << 20;

#[derive(Debug, thiserror::Error)]
pub enum IgtlError {
    #[error("connection: {0}")]
    Io(#[from] std::io::Error),
    #[error("the server closed the connection")]
    Closed,
    #[error("truncated {what}: {got} of {want} bytes")]
    Truncated { what: &'static str, got: usize, want: usize },
    #[error("header version {0} is not supported (1 or 2)")]
    Version(u16),
    #[error("body of {0} bytes exceeds the {MAX_BODY}-byte limit")]
    TooLarge(u64),
    #[error("CRC mismatch: header says {header:#018x}, body gives {body:#018x}")]
    Crc { header: u64, body: u64 },
    #[error("malformed {kind} message: {why}")]
    Malformed { kind: String, why: String },
}

/// CRC-64/ECMA-182 (polynomial 0x42F0E1EBA9EA3693, initial 0, not reflected, no final xor).
pub fn crc64(data: &[u8]) -> u64 {
    const POLY: u64 = 0x42F0_E1EB_A9EA_3693;
    static TABLE: std::sync::OnceLock<[u64; 256]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut t = [0u64; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = (i as u64) << 56;
            for _ in 0..8 {
                c = if c & (1 << 63) != 0 { (c << 1) ^ POLY } else { c << 1 };
            }
            *e = c;
        }
        t
    });
    data.iter().fold(0u64, |crc, &b| t[(((crc >> 56) as u8) ^ b) as usize] ^ (crc << 8))
}

fn cstr(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn put_cstr(out: &mut Vec<u8>, s: &str, n: usize) {
    let b = s.as_bytes();
    let k = b.len().min(n);
    out.extend_from_slice(&b[..k]);
    out.extend(std::iter::repeat_n(0u8, n - k));
}

fn be16(b: &[u8]) -> u16 {
    u16::from_be_bytes([b[0], b[1]])
}
fn be32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}
fn be64(b: &[u8]) -> u64 {
    u64::from_be_bytes(b[..8].try_into().expect("8 bytes"))
}

#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub version: u16,
    pub kind: String,
    pub device: String,
    /// Seconds since the epoch in the upper 32 bits, the fraction (1/2³²) in the lower.
    pub timestamp: u64,
    pub body_size: u64,
    pub crc: u64,
}

impl Header {
    pub fn parse(b: &[u8]) -> Result<Header, IgtlError> {
        if b.len() < HEADER_LEN {
            return Err(IgtlError::Truncated { what: "header", got: b.len(), want: HEADER_LEN });
        }
        let h = Header {
            version: be16(&b[0..]),
            kind: cstr(&b[2..14]),
            device: cstr(&b[14..34]),
            timestamp: be64(&b[34..]),
            body_size: be64(&b[42..]),
            crc: be64(&b[50..]),
        };
        if !(1..=2).contains(&h.version) {
            return Err(IgtlError::Version(h.version));
        }
        if h.body_size > MAX_BODY {
            return Err(IgtlError::TooLarge(h.body_size));
        }
        Ok(h)
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut o = Vec::with_capacity(HEADER_LEN);
        o.extend_from_slice(&self.version.to_be_bytes());
        put_cstr(&mut o, &self.kind, 12);
        put_cstr(&mut o, &self.device, 20);
        o.extend_from_slice(&self.timestamp.to_be_bytes());
        o.extend_from_slice(&self.body_size.to_be_bytes());
        o.extend_from_slice(&self.crc.to_be_bytes());
        o
    }

    /// The timestamp in ns since the epoch.
    pub fn stamp_ns(&self) -> u64 {
        (self.timestamp >> 32) * 1_000_000_000 + (((self.timestamp & 0xffff_ffff) * 1_000_000_000) >> 32)
    }

    pub fn timestamp_from_ns(ns: u64) -> u64 {
        let s = ns / 1_000_000_000;
        let frac = ((ns % 1_000_000_000) << 32).div_ceil(1_000_000_000);
        (s << 32) | frac.min(0xffff_ffff)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    pub fn from_code(c: u8) -> Option<Scalar> {
        Some(match c {
            2 => Scalar::I8,
            3 => Scalar::U8,
            4 => Scalar::I16,
            5 => Scalar::U16,
            6 => Scalar::I32,
            7 => Scalar::U32,
            10 => Scalar::F32,
            11 => Scalar::F64,
            _ => return None,
        })
    }
    pub fn code(self) -> u8 {
        match self {
            Scalar::I8 => 2,
            Scalar::U8 => 3,
            Scalar::I16 => 4,
            Scalar::U16 => 5,
            Scalar::I32 => 6,
            Scalar::U32 => 7,
            Scalar::F32 => 10,
            Scalar::F64 => 11,
        }
    }
    pub fn bytes(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

/// An IMAGE message.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub components: u8,
    pub scalar: Scalar,
    pub big_endian: bool,
    /// true: RAS, false: LPS.
    pub ras: bool,
    /// Voxels along i, j, k.
    pub size: [u16; 3],
    /// Columns i, j, k (direction × spacing, mm) and the centre position, as the protocol
    /// sends them: tx ty tz sx sy sz nx ny nz px py pz.
    pub matrix: [f32; 12],
    pub sub_offset: [u16; 3],
    pub sub_size: [u16; 3],
    /// The (sub-)volume's pixels, i fastest, in `scalar` with the message's byte order.
    pub data: Vec<u8>,
    /// Header-version-2 metadata (key, value), in order.
    pub metadata: Vec<(String, String)>,
}

impl Image {
    /// Pixel spacing along i, j, k (mm): the norms of the matrix columns.
    pub fn spacing(&self) -> [f64; 3] {
        let m = self.matrix.map(f64::from);
        [0, 3, 6].map(|o| (m[o] * m[o] + m[o + 1] * m[o + 1] + m[o + 2] * m[o + 2]).sqrt())
    }

    /// Pixel value `i` (of `sub_size` pixels, first component) as f64.
    pub fn value(&self, i: usize) -> f64 {
        let n = self.scalar.bytes();
        let o = i * n * self.components as usize;
        let b = &self.data[o..o + n];
        let get = |k: usize| -> [u8; 8] {
            let mut a = [0u8; 8];
            for (j, x) in a.iter_mut().enumerate().take(k) {
                *x = if self.big_endian { b[j] } else { b[k - 1 - j] };
            }
            a
        };
        let a = get(n);
        match self.scalar {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_be_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_be_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_be_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_be_bytes(a),
        }
    }
}

/// A message as read from the wire.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Image(Header, Image),
    /// Any other type, body undecoded.
    Other(Header, Vec<u8>),
}

fn bad(kind: &str, why: impl Into<String>) -> IgtlError {
    IgtlError::Malformed { kind: kind.into(), why: why.into() }
}

/// Key/value pairs of a version-2 message.
pub type Metadata = Vec<(String, String)>;

/// Splits a version-2 body into content and metadata.
fn split_v2<'a>(kind: &str, body: &'a [u8]) -> Result<(&'a [u8], Metadata), IgtlError> {
    if body.len() < EXT_HEADER_MIN {
        return Err(bad(kind, format!("{} bytes, shorter than the extended header", body.len())));
    }
    // The C++ library's layout: extended header size, metadata header size (bytes of the index:
    // 2 + 8 per key), metadata size (bytes of keys and values), message id.
    let ext = be16(&body[0..]) as usize;
    let idx_len = be16(&body[2..]) as usize;
    let meta_size = be32(&body[4..]) as usize;
    if ext < EXT_HEADER_MIN || ext > body.len() {
        return Err(bad(kind, format!("extended header size {ext}")));
    }
    if idx_len == 1 || (idx_len >= 2 && !(idx_len - 2).is_multiple_of(8)) {
        return Err(bad(kind, format!("metadata header of {idx_len} bytes (2 + 8 per key)")));
    }
    let tail = idx_len + meta_size;
    if ext + tail > body.len() {
        return Err(bad(kind, format!("metadata of {tail} bytes does not fit a {}-byte body", body.len())));
    }
    let content = &body[ext..body.len() - tail];
    let mut meta = vec![];
    if tail > 0 {
        let m = &body[body.len() - tail..];
        if idx_len == 0 {
            return Err(bad(kind, "metadata without a metadata header"));
        }
        let count = be16(m) as usize;
        if 2 + 8 * count != idx_len {
            return Err(bad(kind, format!("metadata index of {count} keys in a {idx_len}-byte header")));
        }
        let mut at = idx_len;
        for k in 0..count {
            let e = &m[2 + 8 * k..];
            let (ks, vs) = (be16(e) as usize, be32(&e[4..]) as usize);
            if at + ks + vs > m.len() {
                return Err(bad(kind, format!("metadata entry {k} overruns the body")));
            }
            let key = String::from_utf8_lossy(&m[at..at + ks]).into_owned();
            let val = String::from_utf8_lossy(&m[at + ks..at + ks + vs]).into_owned();
            meta.push((key, val));
            at += ks + vs;
        }
    }
    Ok((content, meta))
}

/// Decodes a message from its header and body (CRC checked).
pub fn decode(h: Header, body: Vec<u8>) -> Result<Message, IgtlError> {
    if body.len() as u64 != h.body_size {
        return Err(IgtlError::Truncated { what: "body", got: body.len(), want: h.body_size as usize });
    }
    let crc = crc64(&body);
    if crc != h.crc {
        return Err(IgtlError::Crc { header: h.crc, body: crc });
    }
    if h.kind != "IMAGE" {
        return Ok(Message::Other(h, body));
    }
    let (content, metadata) = if h.version >= 2 { split_v2("IMAGE", &body)? } else { (&body[..], vec![]) };
    if content.len() < IMAGE_HEADER_LEN {
        return Err(bad("IMAGE", format!("{} bytes, shorter than the 72-byte image header", content.len())));
    }
    let c = content;
    let components = c[2];
    let scalar = Scalar::from_code(c[3]).ok_or_else(|| bad("IMAGE", format!("scalar type {}", c[3])))?;
    let big_endian = match c[4] {
        1 => true,
        2 => false,
        e => return Err(bad("IMAGE", format!("endian {e} (1 big, 2 little)"))),
    };
    let ras = match c[5] {
        1 => true,
        2 => false,
        e => return Err(bad("IMAGE", format!("coordinate {e} (1 RAS, 2 LPS)"))),
    };
    let u3 = |o: usize| [be16(&c[o..]), be16(&c[o + 2..]), be16(&c[o + 4..])];
    let size = u3(6);
    let mut matrix = [0f32; 12];
    for (k, m) in matrix.iter_mut().enumerate() {
        *m = f32::from_bits(be32(&c[12 + 4 * k..]));
    }
    let sub_offset = u3(60);
    let sub_size = u3(66);
    if components == 0 || sub_size.contains(&0) {
        return Err(bad("IMAGE", format!("{components} components, sub-volume {sub_size:?}")));
    }
    for a in 0..3 {
        if sub_offset[a] as u32 + sub_size[a] as u32 > size[a] as u32 {
            return Err(bad("IMAGE", format!("sub-volume {sub_offset:?}+{sub_size:?} outside {size:?}")));
        }
    }
    let want = sub_size.iter().map(|&s| s as usize).product::<usize>() * components as usize * scalar.bytes();
    let data = &c[IMAGE_HEADER_LEN..];
    if data.len() != want {
        return Err(bad(
            "IMAGE",
            format!("{} pixel bytes for {sub_size:?} × {components} × {}", data.len(), scalar.bytes()),
        ));
    }
    if !matrix.iter().all(|v| v.is_finite()) {
        return Err(bad("IMAGE", "non-finite matrix"));
    }
    let img = Image {
        components,
        scalar,
        big_endian,
        ras,
        size,
        matrix,
        sub_offset,
        sub_size,
        data: data.to_vec(),
        metadata,
    };
    Ok(Message::Image(h, img))
}

/// Encodes an IMAGE message (header version 1, or 2 with the extended header and metadata).
pub fn encode_image(img: &Image, version: u16, device: &str, timestamp: u64) -> Vec<u8> {
    let mut c = Vec::with_capacity(IMAGE_HEADER_LEN + img.data.len());
    c.extend_from_slice(&1u16.to_be_bytes());
    c.push(img.components);
    c.push(img.scalar.code());
    c.push(if img.big_endian { 1 } else { 2 });
    c.push(if img.ras { 1 } else { 2 });
    for s in img.size {
        c.extend_from_slice(&s.to_be_bytes());
    }
    for m in img.matrix {
        c.extend_from_slice(&m.to_bits().to_be_bytes());
    }
    for s in img.sub_offset.iter().chain(&img.sub_size) {
        c.extend_from_slice(&s.to_be_bytes());
    }
    c.extend_from_slice(&img.data);
    let body = if version >= 2 {
        let mut index = vec![];
        let mut values = vec![];
        if !img.metadata.is_empty() {
            index.extend_from_slice(&(img.metadata.len() as u16).to_be_bytes());
            for (k, v) in &img.metadata {
                index.extend_from_slice(&(k.len() as u16).to_be_bytes());
                index.extend_from_slice(&3u16.to_be_bytes()); // US-ASCII (IANA 3)
                index.extend_from_slice(&(v.len() as u32).to_be_bytes());
                values.extend_from_slice(k.as_bytes());
                values.extend_from_slice(v.as_bytes());
            }
        }
        let mut b = Vec::with_capacity(EXT_HEADER_MIN + c.len() + index.len() + values.len());
        b.extend_from_slice(&(EXT_HEADER_MIN as u16).to_be_bytes());
        b.extend_from_slice(&(index.len() as u16).to_be_bytes());
        b.extend_from_slice(&(values.len() as u32).to_be_bytes());
        b.extend_from_slice(&0u32.to_be_bytes()); // message id
        b.extend_from_slice(&c);
        b.extend_from_slice(&index);
        b.extend_from_slice(&values);
        b
    } else {
        c
    };
    let h = Header {
        version,
        kind: "IMAGE".into(),
        device: device.into(),
        timestamp,
        body_size: body.len() as u64,
        crc: crc64(&body),
    };
    let mut out = h.encode();
    out.extend_from_slice(&body);
    out
}

/// Reads one whole message from a stream.
pub fn read_message(r: &mut impl Read) -> Result<Message, IgtlError> {
    let mut hb = [0u8; HEADER_LEN];
    read_full(r, &mut hb, "header", true)?;
    let h = Header::parse(&hb)?;
    let mut body = vec![0u8; h.body_size as usize];
    read_full(r, &mut body, "body", false)?;
    decode(h, body)
}

fn read_full(r: &mut impl Read, buf: &mut [u8], what: &'static str, at_boundary: bool) -> Result<(), IgtlError> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) if got == 0 && at_boundary => return Err(IgtlError::Closed),
            Ok(0) => return Err(IgtlError::Truncated { what, got, want: buf.len() }),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

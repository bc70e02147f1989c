//! sensor_msgs: Image and JointState.

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// An uncompressed image; row `r`, column `c` of a mono8 image is `data[r * step + c]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "serde_bytes_compat")]
    pub data: Vec<u8>,
}

/// What is wrong with an image's geometry or encoding.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageError {
    #[error("encoding is {found:?}, expected {expected:?}")]
    Encoding { found: String, expected: &'static str },
    #[error("image is {width}x{height}, expected {ew}x{eh}")]
    Size { width: u32, height: u32, ew: u32, eh: u32 },
    #[error("data holds {len} bytes, but step {step} x height {height} needs {need}")]
    DataLength { len: usize, step: u32, height: u32, need: usize },
    #[error("step {step} is shorter than width {width} x {bpp} bytes per pixel")]
    Step { step: u32, width: u32, bpp: usize },
    #[error("image is empty ({width}x{height})")]
    Empty { width: u32, height: u32 },
}

/// Bytes per pixel of the encodings sononav handles.
pub fn bytes_per_pixel(encoding: &str) -> Option<usize> {
    Some(match encoding {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        "32FC1" => 4,
        "64FC1" => 8,
        "rgb8" | "bgr8" | "8UC3" => 3,
        "rgba8" | "bgra8" | "8UC4" => 4,
        _ => return None,
    })
}

impl Image {
    /// A mono8 image from row-major pixels (`data.len()` must be `width * height`).
    pub fn mono8(header: Header, width: u32, height: u32, data: Vec<u8>) -> Self {
        debug_assert_eq!(data.len(), width as usize * height as usize);
        Image { header, height, width, encoding: "mono8".into(), is_bigendian: 0, step: width, data }
    }

    /// A 32FC1 image (little-endian floats) from row-major values.
    pub fn float32(header: Header, width: u32, height: u32, values: &[f32]) -> Self {
        let data = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        Image { header, height, width, encoding: "32FC1".into(), is_bigendian: 0, step: width * 4, data }
    }

    /// Checks that step and data length agree with width, height and encoding.
    pub fn validate(&self) -> Result<(), ImageError> {
        if self.width == 0 || self.height == 0 {
            return Err(ImageError::Empty { width: self.width, height: self.height });
        }
        let bpp = bytes_per_pixel(&self.encoding).unwrap_or(1);
        if (self.step as usize) < self.width as usize * bpp {
            return Err(ImageError::Step { step: self.step, width: self.width, bpp });
        }
        let need = self.step as usize * self.height as usize;
        if self.data.len() < need {
            return Err(ImageError::DataLength { len: self.data.len(), step: self.step, height: self.height, need });
        }
        Ok(())
    }

    /// Row-major mono8 pixels without row padding, after validation.
    pub fn mono8_pixels(&self) -> Result<Vec<u8>, ImageError> {
        if self.encoding != "mono8" && self.encoding != "8UC1" {
            return Err(ImageError::Encoding { found: self.encoding.clone(), expected: "mono8" });
        }
        self.validate()?;
        let (w, s) = (self.width as usize, self.step as usize);
        Ok((0..self.height as usize).flat_map(|r| self.data[r * s..r * s + w].iter().copied()).collect())
    }
}

/// Joint states; the arrays have the length of `name` or are empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// `uint8[]` as one length-prefixed byte block (not byte-by-byte): same CDR, much faster.
mod serde_bytes_compat {
    use serde::{Deserializer, Serializer, de};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    struct V;
    impl<'de> de::Visitor<'de> for V {
        type Value = Vec<u8>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a byte sequence")
        }
        fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }
        fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }
        fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
            let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
            while let Some(b) = seq.next_element()? {
                out.push(b);
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        d.deserialize_byte_buf(V)
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

crate::ros_message!(Image, "sensor_msgs", "Image");
crate::ros_message!(CompressedImage, "sensor_msgs", "CompressedImage");
crate::ros_message!(JointState, "sensor_msgs", "JointState");

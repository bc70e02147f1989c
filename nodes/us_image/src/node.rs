//! The us_image node's logic without DDS: an IMAGE message or a relayed sensor_msgs/Image in,
//! the policy's `/us/image` (mono8, `out_size`², stamped) out, or the reason it was dropped.

use crate::igtl::{Header as IgtlHeader, Image as IgtlImage};
use crate::process::{Crop, Frame, Params, ProcessError, process};
use sononav_msgs::builtin_interfaces::Time;
use sononav_msgs::sensor_msgs::Image;
use sononav_msgs::std_msgs::Header;

#[derive(Debug, thiserror::Error)]
pub enum DropReason {
    #[error("encoding {0:?} is not supported (mono8, 8UC1, mono16, 16UC1, rgb8, bgr8)")]
    Encoding(String),
    #[error(transparent)]
    Image(#[from] sononav_msgs::sensor_msgs::ImageError),
    #[error(transparent)]
    Process(#[from] ProcessError),
}

/// Node parameters that do not make processing parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    #[error("crop_px {0:?} must be ≥ 0")]
    NegativeCrop(Vec<i64>),
    #[error("give crop_px or crop_mm as [top, left, height, width], not both")]
    Crop,
    #[error("out_size {0} (16…1024) and out_spacing_mm {1} (> 0)")]
    Output(i64, f64),
}

/// Builds the processing parameters from the node's crop parameters (`[top, left, height,
/// width]`, pixels or mm; empty = no crop).
pub fn params(crop_px: &[i64], crop_mm: &[f64], out_size: i64, out_spacing_mm: f64) -> Result<Params, ParamsError> {
    let crop = match (crop_px.len(), crop_mm.len()) {
        (0, 0) => None,
        (4, 0) => {
            if crop_px.iter().any(|v| *v < 0) {
                return Err(ParamsError::NegativeCrop(crop_px.to_vec()));
            }
            Some(Crop::Pixels([0, 1, 2, 3].map(|k| crop_px[k] as usize)))
        }
        (0, 4) => Some(Crop::Mm([crop_mm[0], crop_mm[1], crop_mm[2], crop_mm[3]])),
        _ => return Err(ParamsError::Crop),
    };
    if !((16..=1024).contains(&out_size) && out_spacing_mm > 0.0 && out_spacing_mm.is_finite()) {
        return Err(ParamsError::Output(out_size, out_spacing_mm));
    }
    Ok(Params { crop, out_size: out_size as usize, out_spacing_mm })
}

pub struct UsImage {
    pub params: Params,
    pub frame_id: String,
}

impl UsImage {
    fn message(&self, pixels: Vec<u8>, stamp: Time) -> Image {
        let n = self.params.out_size as u32;
        Image::mono8(Header::new(stamp, self.frame_id.clone()), n, n, pixels)
    }

    /// An OpenIGTLink IMAGE; stamped with its own timestamp when it has one, else `now`.
    pub fn from_igtl(&self, h: &IgtlHeader, img: &IgtlImage, now: Time) -> Result<Image, DropReason> {
        let out = process(&Frame::from_igtl(img), &self.params)?;
        let stamp = if h.timestamp != 0 { Time::from_nanos(h.stamp_ns() as i64) } else { now };
        Ok(self.message(out, stamp))
    }

    /// A relayed frame (pixel spacing `spacing_mm`), keeping its stamp.
    pub fn relay(&self, img: &Image, spacing_mm: [f64; 2]) -> Result<Image, DropReason> {
        img.validate()?;
        let (w, h) = (img.width as usize, img.height as usize);
        let step = img.step as usize;
        let row = |r: usize| &img.data[r * step..];
        let mut grey = Vec::with_capacity(w * h);
        let range = match img.encoding.as_str() {
            "mono8" | "8UC1" => {
                (0..h).for_each(|r| grey.extend(row(r)[..w].iter().map(|&v| v as f64)));
                (0.0, 255.0)
            }
            "mono16" | "16UC1" => {
                for r in 0..h {
                    grey.extend(row(r)[..2 * w].chunks_exact(2).map(|b| {
                        let v = if img.is_bigendian != 0 { [b[0], b[1]] } else { [b[1], b[0]] };
                        u16::from_be_bytes(v) as f64
                    }));
                }
                (0.0, 65535.0)
            }
            "rgb8" | "bgr8" => {
                let rgb = img.encoding == "rgb8";
                for r in 0..h {
                    grey.extend(row(r)[..3 * w].chunks_exact(3).map(|p| {
                        let (r_, b_) = if rgb { (p[0], p[2]) } else { (p[2], p[0]) };
                        0.299 * r_ as f64 + 0.587 * p[1] as f64 + 0.114 * b_ as f64
                    }));
                }
                (0.0, 255.0)
            }
            e => return Err(DropReason::Encoding(e.into())),
        };
        let f = Frame { width: w, height: h, spacing: spacing_mm, pixels: grey, range };
        Ok(self.message(process(&f, &self.params)?, img.header.stamp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_and_relay_encodings() {
        assert!(params(&[], &[], 150, 0.5).unwrap().crop.is_none());
        assert_eq!(params(&[1, 2, 3, 4], &[], 150, 0.5).unwrap().crop, Some(Crop::Pixels([1, 2, 3, 4])));
        assert!(params(&[1, 2, 3, 4], &[1.0, 2.0, 3.0, 4.0], 150, 0.5).is_err());
        assert!(params(&[1, 2, 3], &[], 150, 0.5).is_err());
        assert!(params(&[], &[], 150, 0.0).is_err());
        let node = UsImage { params: params(&[], &[], 150, 0.5).unwrap(), frame_id: "probe".into() };
        let stamp = Time { sec: 5, nanosec: 7 };
        let grey: Vec<u8> = (0..150 * 150).map(|i| (i % 251) as u8).collect();
        let mono = Image::mono8(Header::new(stamp, "grabber"), 150, 150, grey.clone());
        let out = node.relay(&mono, [0.5, 0.5]).unwrap();
        assert_eq!((out.data.clone(), out.header.stamp, out.header.frame_id.as_str()), (grey.clone(), stamp, "probe"));
        // The same picture as bgr8 (grey pixels) and as big-endian mono16 gives the same image.
        let mut bgr = mono.clone();
        bgr.encoding = "bgr8".into();
        bgr.step = 450;
        bgr.data = grey.iter().flat_map(|&v| [v, v, v]).collect();
        assert_eq!(node.relay(&bgr, [0.5, 0.5]).unwrap().data, grey);
        let mut m16 = mono.clone();
        m16.encoding = "mono16".into();
        m16.is_bigendian = 1;
        m16.step = 300;
        m16.data = grey.iter().flat_map(|&v| (v as u16 * 257).to_be_bytes()).collect();
        assert_eq!(node.relay(&m16, [0.5, 0.5]).unwrap().data, grey);
        let mut bad = mono.clone();
        bad.encoding = "yuv422".into();
        assert!(matches!(node.relay(&bad, [0.5, 0.5]), Err(DropReason::Encoding(_))));
        let mut short = mono;
        short.data.truncate(100);
        assert!(matches!(node.relay(&short, [0.5, 0.5]), Err(DropReason::Image(_))));
    }
}

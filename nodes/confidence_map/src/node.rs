//! The confidence_map node's logic, without DDS: `/us/image` in, `/us/confidence` (32FC1,
//! same stamp) and `/us/confidence_roi` out. `main.rs` wires it to the runtime; tests wire it
//! to channels.

use crate::fast::FastConfidence;
use crate::{ConfidenceSolver, Params, roi};
use sononav_msgs::sensor_msgs::{Image, ImageError};
use sononav_msgs::sononav_msgs::RoiConfidence;

/// Why an input image was dropped.
#[derive(Debug, thiserror::Error)]
pub enum DropReason {
    #[error("encoding {0:?} is not supported (mono8/8UC1 or mono16/16UC1 expected)")]
    Encoding(String),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Map(#[from] crate::Error),
}

/// One processed frame.
#[derive(Debug, Clone)]
pub struct Output {
    pub confidence: Image,
    pub roi: RoiConfidence,
}

/// The node's state: parameters and the solver for the current image size.
pub struct ConfidenceNode {
    params: Params,
    /// 1 = exact; k > 1 = the reduced-accuracy mode downsampling by k.
    downsample: usize,
    solver: Option<ConfidenceSolver>,
    fast: Option<FastConfidence>,
    /// The image size the solver was built for.
    size: (usize, usize),
    pixels: Vec<f64>,
    map: Vec<f64>,
}

impl ConfidenceNode {
    /// Exact maps.
    pub fn new(params: Params) -> Result<Self, crate::Error> {
        Self::with_downsample(params, 1)
    }

    /// `downsample` = 1: exact; k > 1: the reduced-accuracy mode of [`crate::fast`].
    pub fn with_downsample(params: Params, downsample: usize) -> Result<Self, crate::Error> {
        params.validate()?;
        if downsample == 0 {
            return Err(crate::Error::Param("downsample must be ≥ 1".into()));
        }
        Ok(ConfidenceNode { params, downsample, solver: None, fast: None, size: (0, 0), pixels: vec![], map: vec![] })
    }

    /// Computes the map of one image; the output keeps the input's header.
    pub fn process(&mut self, img: &Image) -> Result<Output, DropReason> {
        // Bytes per sample; checked before the geometry so the diagnostic names the encoding.
        let bps = match img.encoding.as_str() {
            "mono8" | "8UC1" => 1,
            "mono16" | "16UC1" => 2,
            other => return Err(DropReason::Encoding(other.to_string())),
        };
        img.validate()?;
        let (h, w, step) = (img.height as usize, img.width as usize, img.step as usize);
        self.pixels.clear();
        for r in 0..h {
            let row = &img.data[r * step..r * step + bps * w];
            if bps == 1 {
                self.pixels.extend(row.iter().map(|&v| v as f64));
            } else {
                let be = img.is_bigendian != 0;
                self.pixels.extend(row.chunks_exact(2).map(|b| {
                    let v = if be { u16::from_be_bytes([b[0], b[1]]) } else { u16::from_le_bytes([b[0], b[1]]) };
                    v as f64
                }));
            }
        }
        self.map.resize(h * w, 0.0);
        if self.size != (h, w) {
            // New image size: redo the symbolic work once.
            self.solver = None;
            self.fast = None;
            self.size = (h, w);
        }
        if self.downsample > 1 {
            if self.fast.is_none() {
                self.fast = Some(FastConfidence::new(h, w, self.downsample)?);
            }
            let fast = self.fast.as_mut().expect("just set");
            fast.compute_into(&self.pixels, &self.params, &mut self.map)?;
        } else {
            if self.solver.is_none() {
                self.solver = Some(ConfidenceSolver::new(h, w)?);
            }
            let solver = self.solver.as_mut().expect("just set");
            solver.compute_into(&self.pixels, &self.params, &mut self.map)?;
        }
        let values: Vec<f32> = self.map.iter().map(|&v| v as f32).collect();
        let confidence = Image::float32(img.header.clone(), img.width, img.height, &values);
        let means = roi::roi_means(&self.map, h, w).map(|v| v as f32);
        Ok(Output { confidence, roi: RoiConfidence { header: img.header.clone(), means } })
    }
}

impl Output {
    /// The two messages, as the node publishes them.
    pub fn messages(self) -> (Image, RoiConfidence) {
        (self.confidence, self.roi)
    }
}

//! view_recognizer: tells the standard views of the lumbar spine (PSL, PSAP, TSP) from
//! background in single ultrasound images (DESIGN.md §7, the paper's second agent).
//!
//! - [`dataset`]: the labelling protocol over virtual patients (poses in metres/radians,
//!   thresholds in mm/degrees, SSIM as DESIGN.md §3) and the labelled image set.
//! - [`msf`]: multi-scale fusion — 100 %, 75 %, 50 % centre crops resized to the model input,
//!   as 3 channels in [0, 1].
//! - [`model`]: the networks in tch (VGG-16 `paper`, a small `cpu` backbone), safetensors.
//! - [`train`]: presets (the `cpu` one validates on held-out training subjects and keeps the
//!   best epoch), training with progress bar, CSV log and checkpoints; prediction;
//!   [`train::DEFAULT_WEIGHTS`], the shipped model everything loads by default.
//! - [`metrics`]: precision, recall, F1 (macro) and the confusion matrix (markdown, PNG).
//! - [`node`]: the node's logic without DDS: mono8 `/us/image` in, `/view/recognition`
//!   (4 probabilities + the image stamp) out.

pub mod dataset;
pub mod error;
pub use error::Error;
pub mod metrics;
pub mod model;
pub mod msf;
pub mod node;
pub mod train;

use scan_model::StdView;
use serde::{Deserialize, Serialize};

/// The four classes, in the order of `ViewRecognition::probabilities`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Class {
    Psl = 0,
    Psap = 1,
    Tsp = 2,
    Background = 3,
}

impl Class {
    pub const ALL: [Class; 4] = [Class::Psl, Class::Psap, Class::Tsp, Class::Background];
    pub fn from_index(i: usize) -> Option<Class> {
        Class::ALL.get(i).copied()
    }
    pub fn name(self) -> &'static str {
        match self {
            Class::Psl => "PSL",
            Class::Psap => "PSAP",
            Class::Tsp => "TSP",
            Class::Background => "background",
        }
    }
    /// The standard view a class stands for (None for background).
    pub fn view(self) -> Option<StdView> {
        match self {
            Class::Psl => Some(StdView::Psl),
            Class::Psap => Some(StdView::Psap),
            Class::Tsp => Some(StdView::Tsp),
            Class::Background => None,
        }
    }
}

impl From<StdView> for Class {
    fn from(v: StdView) -> Class {
        match v {
            StdView::Psl => Class::Psl,
            StdView::Psap => Class::Psap,
            StdView::Tsp => Class::Tsp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_class_names_its_view_and_back() {
        for v in [StdView::Psl, StdView::Psap, StdView::Tsp] {
            assert_eq!(Class::from(v).view(), Some(v));
        }
        assert_eq!(Class::Background.view(), None);
    }
}

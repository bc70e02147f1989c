//! What can go wrong making a virtual patient or an image from one.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A spec, imaging or probe setting out of range (the reason names it).
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Volume(#[from] crate::volume::VolumeError),
    #[error(transparent)]
    File(#[from] crate::io::IoError),
    #[error(transparent)]
    Skin(#[from] crate::skin::SkinError),
    #[error(transparent)]
    Reconstruct(#[from] crate::reconstruct::ReconError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{what}: {source}")]
    In { what: String, source: Box<SimError> },
    #[error("{0} needs a v2 patient (its anatomy)")]
    NeedsV2(&'static str),
    /// An image that cannot be measured (wrong size, no tissue).
    #[error("{0}")]
    Image(String),
}

impl SimError {
    /// This error, said of `what` (a file, a patient).
    pub fn of(self, what: impl std::fmt::Display) -> SimError {
        SimError::In { what: what.to_string(), source: Box::new(self) }
    }
}

pub type Result<T, E = SimError> = std::result::Result<T, E>;

//! What can go wrong training, evaluating, saving or loading a navigation policy.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting out of range, or settings that do not fit together (the reason names them).
    #[error("{0}")]
    Config(String),
    /// A file or folder that could not be read or written, or does not hold what it should.
    #[error("{path}: {reason}")]
    File { path: PathBuf, reason: String },
    #[error(transparent)]
    Torch(#[from] tch::TchError),
    #[error(transparent)]
    Yaml(#[from] serde_yaml::Error),
    #[error(transparent)]
    Sim(#[from] sim_probe::SimError),
    #[error(transparent)]
    Confidence(#[from] confidence_map::Error),
    #[error(transparent)]
    Coordinator(#[from] coordinator::ConfigError),
    #[error(transparent)]
    Step(#[from] scan_model::step::StepConfigError),
    #[error(transparent)]
    Episode(#[from] coordinator::inproc::RunError),
    #[error(transparent)]
    Checkpoint(#[from] crate::ckpt::CkptError),
    /// Training or evaluation that cannot go on (a diverged loss, no start far enough).
    #[error("{0}")]
    Run(String),
}

impl Error {
    /// An error about `path` (an I/O error, an unreadable file).
    pub fn at<E: std::fmt::Display>(path: impl AsRef<std::path::Path>) -> impl FnOnce(E) -> Error {
        let path = path.as_ref().to_path_buf();
        move |e| Error::File { path, reason: e.to_string() }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

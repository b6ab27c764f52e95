//! Errors of the SLAM core, with the frame, sensor or field at fault.

/// An error from a front-end, matcher, map or the SLAM pipeline.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// A configuration value is invalid; `field` is its path, e.g. `frontend.sonar.channels`.
    #[error("{field}: {message}")]
    Config { field: String, message: String },
    /// A frame's content is unusable (NaN, empty, shape differs from the header).
    #[error("frame {index}: {message}")]
    BadFrame { index: u64, message: String },
    /// A saved state file is corrupt or of another version.
    #[error("{path}: {message}")]
    State { path: String, message: String },
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
}

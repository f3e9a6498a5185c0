//! One error type for everything the renderer can refuse or fail at.
//!
//! Every variant carries enough context (a field path, a file and line, the adapters
//! that were found) for a person to fix the input without reading the source.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The scene spec is malformed or names a value out of range. `path` is the
    /// dotted field path (`camera.zoom`, `meshes.skull.opacity`).
    #[error("scene spec: {path}: {message}")]
    Spec { path: String, message: String },

    /// The model file is unreadable or not a valid triangle mesh.
    #[error("{}{}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Model {
        file: PathBuf,
        line: Option<usize>,
        message: String,
    },

    /// A configuration file other than a scene spec (e.g. `models/catalogue.json`) is
    /// malformed or asks for something out of range.
    #[error("{}: {message}", file.display())]
    Config { file: PathBuf, message: String },

    /// No graphics adapter matched the request.
    #[error(
        "no graphics adapter matches {wanted}. Found: {}. \
         For a CPU renderer install Mesa's lavapipe (`apt-get install mesa-vulkan-drivers`); \
         choose an adapter with DIAPHANE_ADAPTER=cpu|gpu|<name substring>",
        if found.is_empty() { "none".to_string() } else { found.join("; ") }
    )]
    NoAdapter { wanted: String, found: Vec<String> },

    /// The scene exceeds what the device (or the renderer's declared limits) can hold.
    #[error("scene too large: {0}")]
    Limit(String),

    /// The GPU reported an error (validation, out of memory, device lost).
    #[error("GPU error: {0}")]
    Gpu(String),

    /// Writing outputs failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// PNG encoding failed.
    #[error("encoding {}: {message}", path.display())]
    Encode { path: PathBuf, message: String },

    /// Two images that cannot be compared (of different sizes, or empty).
    #[error("images cannot be compared: {0}")]
    Compare(String),

    /// An error in a file's contents, naming the file.
    #[error("in {}: {source}", file.display())]
    InFile {
        file: PathBuf,
        #[source]
        source: Box<RenderError>,
    },
}

impl RenderError {
    pub(crate) fn spec(path: impl Into<String>, message: impl Into<String>) -> Self {
        RenderError::Spec {
            path: path.into(),
            message: message.into(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RenderError::Io {
            path: path.into(),
            source,
        }
    }

    /// This error, as one in the contents of `file`.
    pub fn in_file(self, file: &std::path::Path) -> Self {
        RenderError::InFile {
            file: file.to_path_buf(),
            source: Box::new(self),
        }
    }
}

pub type Result<T, E = RenderError> = std::result::Result<T, E>;

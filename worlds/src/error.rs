//! Errors of world loading and building; each names the world file and the bad field.

/// Why a world could not be loaded or built.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The world file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The world file.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{file}: TOML syntax error: {message}")]
    Syntax {
        /// The world file.
        file: String,
        /// Parser message (with line and column).
        message: String,
    },
    /// A field has a wrong type, an unknown key, or a value that fails validation.
    #[error("{file}: {field}: {message}")]
    Field {
        /// The world file.
        file: String,
        /// Path of the bad field, e.g. `walls[3].thickness_m`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An imported mesh file is missing or malformed.
    #[error("{file}: {field}: mesh file `{path}`: {message}")]
    Mesh {
        /// The world file.
        file: String,
        /// Path of the mesh entry, e.g. `meshes[0].path`.
        field: String,
        /// The mesh file as resolved.
        path: String,
        /// What is wrong (with a line number for text formats).
        message: String,
    },
    /// `World::bundled` was asked for a name that is not bundled.
    #[error("unknown bundled world `{name}` (bundled: {available})")]
    UnknownBundled {
        /// The requested name.
        name: String,
        /// Comma-separated bundled names.
        available: String,
    },
    /// The geometry is empty or parry rejected it.
    #[error("{file}: building the triangle mesh: {message}")]
    Geometry {
        /// The world file.
        file: String,
        /// What is wrong.
        message: String,
    },
}

/// A validation failure before the file name is known: field path and message.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldError {
    /// Path of the bad field, e.g. `walls[3].thickness_m`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl FieldError {
    /// A failure of `field` with `message`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError { field: field.into(), message: message.into() }
    }

    /// Attach the world file name.
    pub fn in_file(self, file: &str) -> WorldError {
        WorldError::Field { file: file.to_string(), field: self.field, message: self.message }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for FieldError {}

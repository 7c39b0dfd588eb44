//! The one error type of the embedders.

use std::fmt;
use std::path::PathBuf;

/// Why a text could not be embedded or a model could not be loaded.
#[derive(Debug)]
pub enum EmbedError {
    /// The text holds no word to embed (empty or only whitespace/punctuation).
    EmptyText,
    /// Model files are missing from `dir`; `hint` says how to get them.
    ModelMissing {
        /// The directory that was searched.
        dir: PathBuf,
        /// File names not found there.
        missing: Vec<&'static str>,
        /// What to run to fetch them.
        hint: &'static str,
    },
    /// A model file exists but could not be read or parsed.
    Load {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The model failed while embedding (tokeniser or tensor error).
    Inference(String),
    /// No model directory was configured and none could be derived (no `$HOME`).
    NoModelDir,
}

impl fmt::Display for EmbedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmbedError::EmptyText => write!(f, "nothing to embed: the text has no words"),
            EmbedError::ModelMissing { dir, missing, hint } => write!(
                f,
                "model files missing in {}: {}; {hint}",
                dir.display(),
                missing.join(", ")
            ),
            EmbedError::Load { path, reason } => {
                write!(f, "cannot load {}: {reason}", path.display())
            }
            EmbedError::Inference(reason) => write!(f, "embedding failed: {reason}"),
            EmbedError::NoModelDir => write!(
                f,
                "no model directory: set SERP_MINILM_DIR, XDG_CACHE_HOME or HOME"
            ),
        }
    }
}

impl std::error::Error for EmbedError {}

//! Reading scene graphs from files (and writing them back).
//!
//! - [`json`]: serp's own hierarchical JSON format, read and written;
//! - [`hovsg`]: the directory a HOV-SG mapping run exports, read only.
//!
//! Both report every problem as a [`GraphFileError`] naming the file and, where the JSON
//! has one, the path of the offending field.

pub mod hovsg;
pub mod json;

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::error::{FileErrorKind, GraphFileError};

/// The text of `file`, or an error naming it.
pub(crate) fn read_text(file: &Path) -> Result<String, GraphFileError> {
    std::fs::read_to_string(file).map_err(|e| GraphFileError::new(file, "", FileErrorKind::Io(e)))
}

/// Parses `text` (the content of `file`) as a `T`; a failure names the field path.
pub(crate) fn parse<T: DeserializeOwned>(file: &Path, text: &str) -> Result<T, GraphFileError> {
    let json_error = |e: serde_json::Error| FileErrorKind::Json(e.to_string());
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        GraphFileError::new(file, field, json_error(e.into_inner()))
    })?;
    de.end()
        .map_err(|e| GraphFileError::new(file, "", json_error(e)))?;
    Ok(value)
}

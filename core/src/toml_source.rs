//! TOML text with errors that say where: file, line and field path. Used for every TOML file
//! serp reads (daemon config, simulator scenarios, vehicle profiles), so that an operator
//! always gets `serpd.toml: line 12: mpc.eta: 1e9 is outside [0, 100]`.
//!
//! Only text is parsed here; reading the file is the caller's business (this crate does no
//! I/O).

use serde::de::DeserializeOwned;
use serde_path_to_error::Segment;
use std::fmt;
use std::ops::Range;

/// A TOML file that could not be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SourceError {
    /// The file name or path the text came from.
    pub file: String,
    /// 1-based line of the offending text, when known.
    pub line: Option<usize>,
    /// Field path (`lidar.rays`, `door[0].width`) or element (`door "kitchen"`, `wall[2]`);
    /// empty for syntax errors.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl SourceError {
    /// An error about the file as a whole (unreadable, missing).
    pub fn file(file: impl Into<String>, message: impl fmt::Display) -> Self {
        SourceError {
            file: file.into(),
            line: None,
            field: String::new(),
            message: message.to_string(),
        }
    }
}

impl fmt::Display for SourceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ": line {line}")?;
        }
        if !self.field.is_empty() {
            write!(f, ": {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SourceError {}

/// The text being parsed and its name, for error messages.
#[derive(Clone, Copy, Debug)]
pub struct Source<'a> {
    /// The TOML text.
    pub text: &'a str,
    /// Its file name, as errors should show it.
    pub file: &'a str,
}

impl Source<'_> {
    /// An error at byte `span` (if known) of the text.
    pub fn error(
        &self,
        span: Option<Range<usize>>,
        field: String,
        message: impl fmt::Display,
    ) -> SourceError {
        SourceError {
            file: self.file.to_owned(),
            line: span.map(|s| line_of(self.text, s.start)),
            field,
            message: message.to_string(),
        }
    }

    /// TOML → `T`, with the line and field path of any syntax or type error (unknown keys
    /// are errors when `T` denies them).
    pub fn deserialize<T: DeserializeOwned>(&self) -> Result<T, SourceError> {
        let de = toml::Deserializer::parse(self.text)
            .map_err(|e| self.error(e.span(), String::new(), e.message()))?;
        serde_path_to_error::deserialize(de).map_err(|e| {
            let field = field_path(e.path());
            let inner = e.into_inner();
            self.error(inner.span(), field, inner.message())
        })
    }

    /// The span of the line that sets `key` in the table whose header starts at byte
    /// `table.start`: the first line, up to the next `[header]`, that starts with the key and
    /// then `=`.
    pub fn key_span(&self, table: Range<usize>, key: &str) -> Option<Range<usize>> {
        let body = self.text.get(table.start..)?;
        let mut offset = table.start;
        for (i, line) in body.split_inclusive('\n').enumerate() {
            let trimmed = line.trim_start();
            if i > 0 && trimmed.starts_with('[') {
                return None;
            }
            let rest = trimmed.strip_prefix(key);
            if rest.is_some_and(|r| r.trim_start().starts_with('=')) {
                return Some(offset..offset + line.len());
            }
            offset += line.len();
        }
        None
    }
}

/// 1-based line number of byte `offset` in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    1 + text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// `door[0].width`-style path, without the private keys of `toml::Spanned` wrappers.
fn field_path(path: &serde_path_to_error::Path) -> String {
    let mut out = String::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if key.starts_with("$__serde_spanned") {
                    continue;
                }
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Doc {
        top: u32,
        table: Inner,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        value: f64,
    }

    fn error(text: &str) -> SourceError {
        Source {
            text,
            file: "x.toml",
        }
        .deserialize::<Doc>()
        .unwrap_err()
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let ok: Doc = Source {
            text: "top = 1\n[table]\nvalue = 2.5\n",
            file: "x.toml",
        }
        .deserialize()
        .unwrap();
        assert_eq!((ok.top, ok.table.value), (1, 2.5));
        let e = error("top = 1\n[table]\nvalue = \"high\"\n");
        assert_eq!((e.line, e.field.as_str()), (Some(3), "table.value"));
        assert!(
            e.to_string().starts_with("x.toml: line 3: table.value: "),
            "{e}"
        );
        let e = error("top = 1\n[table]\nvalue = 1.0\nvalu = 2.0\n");
        assert_eq!((e.line, e.field.as_str()), (Some(4), "table.valu"), "{e}");
        assert!(e.message.contains("unknown field"), "{e}");
        let e = error("top = 1\n[table\n");
        assert_eq!((e.line, e.field.as_str()), (Some(2), ""), "{e}");
        let e = error("[table]\nvalue = 1.0\n");
        assert!(e.message.contains("missing field `top`"), "{e}");
    }

    #[test]
    fn key_span_finds_the_line_within_its_table() {
        let text = "[a]\nx = 1\n[b]\nx = 2\ny = 3\n";
        let src = Source {
            text,
            file: "k.toml",
        };
        let b = text.find("[b]").unwrap();
        let span = src.key_span(b..b + 3, "x").unwrap();
        assert_eq!(line_of(text, span.start), 4);
        assert_eq!(src.key_span(0..3, "y"), None, "y is not in [a]");
    }
}

//! Errors of the scene graph and of its files.
//!
//! [`GraphError`] says what is wrong with a graph or a request on it (an unknown id, a
//! duplicate, a negative size); [`GraphFileError`] adds which file, and where in it, the
//! problem was found, so a bad scene graph is reported as e.g.
//! `home.json: root.floors[0].rooms[2].objects[1].position: expected 3 numbers`.

use std::fmt;
use std::path::{Path, PathBuf};

/// A violated rule of the scene graph model, or a request naming nodes that do not fit it.
///
/// Returned by the building and mutating methods of [`SceneGraph`](crate::SceneGraph) and
/// by its queries; loaders wrap it in a [`GraphFileError`] with the file and field.
#[derive(Debug, Clone, PartialEq)]
pub enum GraphError {
    /// A node id is the empty string (ids are how plans and feedback name nodes).
    EmptyId,
    /// A node's tag (its category, e.g. `"sink"`) is empty or only whitespace.
    EmptyTag {
        /// Id of the node without a tag.
        id: String,
    },
    /// Two nodes share an id; ids are unique across all levels of the graph.
    DuplicateId(String),
    /// No node has this id.
    UnknownNode(String),
    /// The node exists but is not of the level the request needs.
    WrongKind {
        /// Id of the node.
        id: String,
        /// The level the request needed (`"floor"`, `"room"` or `"object"`).
        expected: &'static str,
    },
    /// A number that must be finite (position, size, width, embedding) is NaN or infinite.
    NonFinite {
        /// Id of the node, or `"from-to"` for an edge.
        id: String,
        /// Name of the field holding the number.
        field: &'static str,
    },
    /// A node size component (m) is negative.
    NegativeSize {
        /// Id of the node.
        id: String,
    },
    /// A passage width (m) is zero or negative.
    NonPositiveWidth {
        /// The two rooms of the passage.
        rooms: [String; 2],
    },
    /// An edge joins a room to itself.
    SelfEdge(String),
    /// Two edges join the same pair of rooms; an edge is named by its two rooms, so there
    /// is at most one per pair.
    DuplicateEdge([String; 2]),
    /// No edge joins the two rooms.
    NoEdge([String; 2]),
    /// An embedding vector has no elements.
    EmptyEmbedding {
        /// Id of the node.
        id: String,
    },
    /// An embedding's length differs from the graph's (all vectors of one graph are
    /// compared with each other, so they must come from one model).
    EmbeddingDim {
        /// Id of the node.
        id: String,
        /// Length of the embeddings already in the graph.
        expected: usize,
        /// Length of this node's embedding.
        found: usize,
    },
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EmptyId => write!(f, "empty node id"),
            Self::EmptyTag { id } => write!(f, "node {id:?} has an empty tag"),
            Self::DuplicateId(id) => write!(f, "duplicate node id {id:?}"),
            Self::UnknownNode(id) => write!(f, "unknown node {id:?}"),
            Self::WrongKind { id, expected } => write!(f, "node {id:?} is not a {expected}"),
            Self::NonFinite { id, field } => write!(f, "{id:?}: {field} is not finite"),
            Self::NegativeSize { id } => write!(f, "node {id:?} has a negative size"),
            Self::NonPositiveWidth { rooms: [a, b] } => {
                write!(f, "passage {a:?}-{b:?} has a width that is not positive")
            }
            Self::SelfEdge(id) => write!(f, "edge joins room {id:?} to itself"),
            Self::DuplicateEdge([a, b]) => write!(f, "second edge between {a:?} and {b:?}"),
            Self::NoEdge([a, b]) => write!(f, "no edge between {a:?} and {b:?}"),
            Self::EmptyEmbedding { id } => write!(f, "node {id:?} has an empty embedding"),
            Self::EmbeddingDim {
                id,
                expected,
                found,
            } => write!(
                f,
                "node {id:?} has a {found}-d embedding, the graph's are {expected}-d"
            ),
        }
    }
}

impl std::error::Error for GraphError {}

/// What went wrong while reading or writing a scene graph file.
#[derive(Debug)]
pub enum FileErrorKind {
    /// The file or directory could not be read or written.
    Io(std::io::Error),
    /// The text is not JSON of the expected shape (serde's message).
    Json(String),
    /// The content parsed but breaks a rule of the graph model.
    Graph(GraphError),
    /// The content parsed but cannot be converted (e.g. an empty vertex list).
    Invalid(String),
}

/// A scene graph file error: the file, the field path inside it (when known) and the cause.
///
/// Displayed as `file: field.path: message` (or `file: message` without a path).
#[derive(Debug)]
pub struct GraphFileError {
    /// The file (or directory) the error was found in.
    pub file: PathBuf,
    /// Path of the offending field, e.g. `root.floors[0].rooms[2].position`; empty when
    /// the error concerns the whole file.
    pub field: String,
    /// The cause.
    pub kind: FileErrorKind,
}

impl GraphFileError {
    /// An error in `file` at `field` (empty for the whole file).
    pub fn new(file: &Path, field: impl Into<String>, kind: FileErrorKind) -> Self {
        Self {
            file: file.to_path_buf(),
            field: field.into(),
            kind,
        }
    }
}

impl fmt::Display for GraphFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.file.display())?;
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        match &self.kind {
            FileErrorKind::Io(e) => write!(f, "{e}"),
            FileErrorKind::Json(m) | FileErrorKind::Invalid(m) => write!(f, "{m}"),
            FileErrorKind::Graph(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for GraphFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            FileErrorKind::Io(e) => Some(e),
            FileErrorKind::Graph(e) => Some(e),
            FileErrorKind::Json(_) | FileErrorKind::Invalid(_) => None,
        }
    }
}

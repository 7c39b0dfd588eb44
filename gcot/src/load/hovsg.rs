//! Scene graphs exported by HOV-SG (hierarchical open-vocabulary 3D scene graphs).
//!
//! HOV-SG's `save_graph` writes one JSON file per node (next to a `.ply` point cloud this
//! loader does not read):
//!
//! - `graph/floors/<f>.json`: `floor_id`, `name`, `vertices` (the 8 corners of the floor's
//!   bounding box, `[x, y, z]`), `floor_height`, `floor_zero_level`;
//! - `graph/rooms/<f>_<r>.json`: `room_id`, `name`, `floor_id`, `vertices` (the room's
//!   footprint as ground-plane points `[x, z]`; `[x, y, z]` points are accepted too),
//!   `room_height`, `room_zero_level`, `embeddings` (one CLIP feature per representative
//!   view);
//! - `graph/objects/<f>_<r>_<o>.json`: `object_id`, `room_id`, `name`, `vertices` (the
//!   object's points as `[x, z]`, or the 8 corners `[x, y, z]` of its box after merging),
//!   `embedding` (a CLIP feature, or `""` when there is none).
//!
//! Other fields (`rooms`, `objects`, `represent_images`, …) are ignored; the parent of a
//! room or object is its `floor_id` or `room_id`. Ids may be strings or integers.
//!
//! Conversion to serp's model:
//!
//! - HOV-SG is y-up; serp is z-up. A point `[x, y, z]` becomes `[x, −z, y]` (a rotation
//!   of +90° about x, so the frame stays right-handed) and a ground-plane `[x, z]` becomes
//!   `[x, −z]` at the height of the room's floor.
//! - A floor's position and size are the centre and extent of its vertices' bounding box.
//! - A room's footprint is the bounding box of its vertices in the ground plane; its
//!   vertical extent runs from `room_zero_level` (else the floor's `floor_zero_level`)
//!   over `room_height` (else `floor_height`), else from the vertices themselves. Its
//!   position is the centre of that box, its embedding the mean of its view embeddings.
//! - An object's position is the mean of its vertices and its size the extent of their
//!   bounding box.
//! - Tags are the `name`s; a missing or blank name becomes `"floor"`, `"room"` or
//!   `"object"`. The root is `"building"` and the scene is named after the directory.
//! - HOV-SG has no doors. Two rooms of one floor are taken to be connected when their
//!   footprints touch or overlap to within a tolerance (m) along a boundary longer than
//!   that tolerance (a corner contact is no passage). The passage is placed at the middle
//!   of the shared boundary, at floor height, and its width is that boundary's length.
//!   Floors are not connected to each other (HOV-SG keeps stairs only in its navigation
//!   graph).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{parse, read_text};
use crate::error::{FileErrorKind, GraphError, GraphFileError};
use crate::graph::{Edge, Node, SceneGraph, Vec3};

/// Default footprint contact tolerance (m) for deriving passages between rooms: gaps of a
/// wall's thickness still count as touching.
pub const DEFAULT_TOUCH_TOLERANCE: f64 = 0.15;

/// An id written as a string or a number.
#[derive(Deserialize)]
#[serde(untagged)]
enum HovId {
    Text(String),
    Number(u64),
}

impl HovId {
    fn into_string(self) -> String {
        match self {
            Self::Text(s) => s,
            Self::Number(n) => n.to_string(),
        }
    }
}

/// An object embedding: a vector, or the text `""` HOV-SG writes when it had none.
#[derive(Deserialize)]
#[serde(untagged)]
enum HovEmbedding {
    Vector(Vec<f32>),
    Text(String),
}

#[derive(Deserialize)]
struct FloorFile {
    floor_id: HovId,
    name: Option<String>,
    vertices: Vec<Vec<f64>>,
    floor_height: Option<f64>,
    floor_zero_level: Option<f64>,
}

#[derive(Deserialize)]
struct RoomFile {
    room_id: HovId,
    name: Option<String>,
    floor_id: HovId,
    vertices: Vec<Vec<f64>>,
    room_height: Option<f64>,
    room_zero_level: Option<f64>,
    #[serde(default)]
    embeddings: Vec<Vec<f32>>,
}

#[derive(Deserialize)]
struct ObjectFile {
    object_id: HovId,
    room_id: HovId,
    name: Option<String>,
    vertices: Vec<Vec<f64>>,
    embedding: Option<HovEmbedding>,
}

/// An axis-aligned box in serp's frame.
#[derive(Clone, Copy)]
struct Bounds {
    min: Vec3,
    max: Vec3,
}

impl Bounds {
    fn of(points: &[Vec3]) -> Self {
        let fold = |start: f64, pick: fn(f64, f64) -> f64| {
            [0, 1, 2].map(|k| points.iter().fold(start, |acc, p| pick(acc, p[k])))
        };
        Self {
            min: fold(f64::INFINITY, f64::min),
            max: fold(f64::NEG_INFINITY, f64::max),
        }
    }

    fn centre(&self) -> Vec3 {
        [0, 1, 2].map(|k| (self.min[k] + self.max[k]) / 2.0)
    }

    fn extent(&self) -> Vec3 {
        [0, 1, 2].map(|k| self.max[k] - self.min[k])
    }
}

/// Per-floor levels HOV-SG records, in serp's z (m).
#[derive(Clone)]
struct FloorLevels {
    id: String,
    zero: Option<f64>,
    height: Option<f64>,
}

/// A room's footprint kept for deriving passages.
struct Footprint {
    id: String,
    floor: String,
    bounds: Bounds,
}

/// Reads the HOV-SG export in `dir` (the directory holding `floors/`, `rooms/` and
/// `objects/`, or its parent holding `graph/`), deriving passages between rooms whose
/// footprints touch within `tolerance` metres (see the module docs;
/// [`DEFAULT_TOUCH_TOLERANCE`] is a good start).
pub fn load_hovsg(dir: &Path, tolerance: f64) -> Result<SceneGraph, GraphFileError> {
    let graph_dir = if dir.join("graph").is_dir() {
        dir.join("graph")
    } else {
        dir.to_path_buf()
    };
    let scene_dir = if graph_dir == dir {
        dir.parent()
    } else {
        Some(dir)
    };
    let scene = scene_dir
        .and_then(Path::file_name)
        .map_or_else(|| "hovsg".to_owned(), |n| n.to_string_lossy().into_owned());
    let graph_err = |file: &Path| {
        let file = file.to_path_buf();
        move |e: GraphError| GraphFileError::new(&file, "", FileErrorKind::Graph(e))
    };
    let mut graph = SceneGraph::new(scene, Node::new("building", "building", [0.0; 3]))
        .map_err(graph_err(dir))?;

    let mut levels = Vec::new();
    for file in json_files(&graph_dir.join("floors"))? {
        let f: FloorFile = parse(&file, &read_text(&file)?)?;
        let points = vertices(&file, &f.vertices, 0.0)?;
        let b = Bounds::of(&points);
        let mut node = Node::new(f.floor_id.into_string(), tag(f.name, "floor"), b.centre());
        node.size = b.extent();
        levels.push(FloorLevels {
            id: node.id.clone(),
            zero: f.floor_zero_level,
            height: f.floor_height,
        });
        graph.add_floor(node).map_err(graph_err(&file))?;
    }

    let mut footprints = Vec::new();
    for file in json_files(&graph_dir.join("rooms"))? {
        let r: RoomFile = parse(&file, &read_text(&file)?)?;
        let floor = r.floor_id.into_string();
        let level = levels.iter().find(|l| l.id == floor);
        let zero = r.room_zero_level.or(level.and_then(|l| l.zero));
        let height = r.room_height.or(level.and_then(|l| l.height));
        let points = vertices(&file, &r.vertices, zero.unwrap_or(0.0))?;
        let mut bounds = Bounds::of(&points);
        if let (Some(zero), Some(height)) = (zero, height) {
            bounds.min[2] = zero;
            bounds.max[2] = zero + height;
        }
        let mut node = Node::new(
            r.room_id.into_string(),
            tag(r.name, "room"),
            bounds.centre(),
        );
        node.size = bounds.extent();
        node.embedding = mean(&file, &r.embeddings)?;
        footprints.push(Footprint {
            id: node.id.clone(),
            floor: floor.clone(),
            bounds,
        });
        graph.add_room(&floor, node).map_err(graph_err(&file))?;
    }

    for file in json_files(&graph_dir.join("objects"))? {
        let o: ObjectFile = parse(&file, &read_text(&file)?)?;
        let room = o.room_id.into_string();
        let ground = footprints
            .iter()
            .find(|f| f.id == room)
            .map_or(0.0, |f| f.bounds.min[2]);
        let points = vertices(&file, &o.vertices, ground)?;
        let n = points.len() as f64;
        let centre = [0, 1, 2].map(|k| points.iter().map(|p| p[k]).sum::<f64>() / n);
        let mut node = Node::new(o.object_id.into_string(), tag(o.name, "object"), centre);
        node.size = Bounds::of(&points).extent();
        node.embedding = match o.embedding {
            Some(HovEmbedding::Vector(v)) => Some(v),
            Some(HovEmbedding::Text(t)) if t.is_empty() => None,
            None => None,
            Some(HovEmbedding::Text(t)) => {
                return Err(GraphFileError::new(
                    &file,
                    "embedding",
                    FileErrorKind::Invalid(format!("expected a vector or \"\", found {t:?}")),
                ));
            }
        };
        graph.add_object(&room, node).map_err(graph_err(&file))?;
    }

    for (i, a) in footprints.iter().enumerate() {
        for b in footprints[i + 1..].iter().filter(|b| b.floor == a.floor) {
            if let Some((mid, width)) = shared_boundary(&a.bounds, &b.bounds, tolerance) {
                let edge = Edge::new(&a.id, &b.id, [mid[0], mid[1], a.bounds.min[2]], width);
                graph.add_edge(edge).map_err(graph_err(&graph_dir))?;
            }
        }
    }
    Ok(graph)
}

/// The `.json` files in `dir`, sorted by name (a missing directory is an error).
fn json_files(dir: &Path) -> Result<Vec<PathBuf>, GraphFileError> {
    let io = |e| GraphFileError::new(dir, "", FileErrorKind::Io(e));
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.extension().is_some_and(|e| e == "json") && path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// HOV-SG vertices in serp's frame: `[x, y, z]` → `[x, −z, y]`, ground-plane `[x, z]` →
/// `[x, −z, ground]`. At least one vertex is required.
fn vertices(file: &Path, raw: &[Vec<f64>], ground: f64) -> Result<Vec<Vec3>, GraphFileError> {
    if raw.is_empty() {
        return Err(GraphFileError::new(
            file,
            "vertices",
            FileErrorKind::Invalid("expected at least one vertex".into()),
        ));
    }
    raw.iter()
        .enumerate()
        .map(|(i, v)| match v[..] {
            [x, y, z] => Ok([x, -z, y]),
            [x, z] => Ok([x, -z, ground]),
            _ => Err(GraphFileError::new(
                file,
                format!("vertices[{i}]"),
                FileErrorKind::Invalid(format!("expected 2 or 3 numbers, found {}", v.len())),
            )),
        })
        .collect()
}

/// Element-wise mean of a room's view embeddings (`None` for no views).
fn mean(file: &Path, views: &[Vec<f32>]) -> Result<Option<Vec<f32>>, GraphFileError> {
    let Some(first) = views.first() else {
        return Ok(None);
    };
    let mut sum = vec![0.0f64; first.len()];
    for (i, v) in views.iter().enumerate() {
        if v.len() != sum.len() {
            return Err(GraphFileError::new(
                file,
                format!("embeddings[{i}]"),
                FileErrorKind::Invalid(format!(
                    "a {}-d view embedding, the first is {}-d",
                    v.len(),
                    sum.len()
                )),
            ));
        }
        for (s, x) in sum.iter_mut().zip(v) {
            *s += f64::from(*x);
        }
    }
    let n = views.len() as f64;
    Ok(Some(sum.iter().map(|s| (s / n) as f32).collect()))
}

/// `name` as a tag, or `fallback` when it is missing or blank.
fn tag(name: Option<String>, fallback: &str) -> String {
    name.filter(|n| !n.trim().is_empty())
        .unwrap_or_else(|| fallback.to_owned())
}

/// Where and how wide the boundary two footprints share is, in the ground plane: `None`
/// unless they touch or overlap within `tol` (m) along more than `tol`. The boundary runs
/// along the axis where the boxes overlap most; it is placed at the middle of the overlap
/// (or gap) between them.
fn shared_boundary(a: &Bounds, b: &Bounds, tol: f64) -> Option<([f64; 2], f64)> {
    let lo = [0, 1].map(|k| a.min[k].max(b.min[k]));
    let hi = [0, 1].map(|k| a.max[k].min(b.max[k]));
    let overlap = [hi[0] - lo[0], hi[1] - lo[1]];
    if overlap[0] < -tol || overlap[1] < -tol {
        return None;
    }
    let width = overlap[0].max(overlap[1]);
    (width > tol).then(|| ([0, 1].map(|k| (lo[k] + hi[k]) / 2.0), width))
}

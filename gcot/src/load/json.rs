//! serp's hierarchical scene graph JSON.
//!
//! ```json
//! {"scene": "home",
//!  "root": {"id": "house", "tag": "building", "floors": [
//!    {"id": "ground", "tag": "floor", "position": [0, 0, 0], "size": [12, 9, 2.6], "rooms": [
//!      {"id": "kitchen", "tag": "kitchen", "position": [2, 1.5, 1.3], "size": [4, 3, 2.6],
//!       "objects": [
//!         {"id": "sink_1", "tag": "sink", "position": [0.4, 0.3, 0.9], "size": [0.6, 0.5, 0.2],
//!          "affordances": ["wash", "fill"], "description": "steel sink under the window"}]}]}]},
//!  "edges": [{"from": "kitchen", "to": "hall", "position": [4, 1.5, 1], "width": 0.9}]}
//! ```
//!
//! Required: `scene`; `root.id`, `root.floors`; each floor's `id` and `rooms`; each room's
//! and object's `id`, `tag` and `position`; each edge's `from`, `to`, `position` and
//! `width`. Optional, with their defaults:
//!
//! - root `tag` (`"building"`); floor `tag` (`"floor"`), `position` and `size` (zeros) —
//!   planners reason over rooms and objects, so upper levels may be bare;
//! - room and object `size` (zeros: unknown), `affordances` (none), `description` (empty),
//!   `embedding` (none: not yet embedded); a room's `objects` (none);
//! - `edges` (none: rooms without connectivity) and an edge's `state` (`"open"`, or
//!   `"blocked"`).
//!
//! Positions and sizes are `[x, y, z]` in metres, z up; widths are metres. Unknown fields
//! are errors, so a misspelt optional field is not silently dropped. The writer emits every
//! field except empty affordances, empty descriptions and absent embeddings, so
//! [`parse_json`]`(`[`to_json`]`(g))` equals `g`.

use std::path::Path;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};

use super::{parse, read_text};
use crate::error::{FileErrorKind, GraphError, GraphFileError};
use crate::graph::{Edge, EdgeState, Node, SceneGraph, Vec3};

/// A position or size: exactly three numbers.
#[derive(Debug, Clone, Copy, Serialize)]
struct P3(Vec3);

impl<'de> Deserialize<'de> for P3 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let n = v.len();
        <Vec3>::try_from(v)
            .map(P3)
            .map_err(|_| D::Error::custom(format!("expected 3 numbers, found {n}")))
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    scene: String,
    root: RootFile,
    #[serde(default)]
    edges: Vec<EdgeFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RootFile {
    id: String,
    tag: Option<String>,
    floors: Vec<FloorFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FloorFile {
    id: String,
    tag: Option<String>,
    position: Option<P3>,
    size: Option<P3>,
    rooms: Vec<RoomFile>,
}

/// A room: a node whose children are objects.
type RoomFile = NodeFile<Vec<NodeFile<NoObjects>>>;

/// The fields rooms and objects share, and the children `C` (a room's objects).
#[derive(Serialize, Deserialize)]
#[serde(
    deny_unknown_fields,
    bound(deserialize = "C: Deserialize<'de> + Default")
)]
struct NodeFile<C: Children> {
    id: String,
    tag: String,
    position: P3,
    size: Option<P3>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    affordances: Vec<String>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    description: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    embedding: Option<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Children::is_empty")]
    objects: C,
}

/// What may hang below a node in the file.
trait Children {
    /// Whether there is nothing to write.
    fn is_empty(&self) -> bool;
}

impl<T> Children for Vec<T> {
    fn is_empty(&self) -> bool {
        Vec::is_empty(self)
    }
}

/// The children of an object: none; an `objects` field on an object is an error.
#[derive(Default, Serialize)]
struct NoObjects;

impl Children for NoObjects {
    fn is_empty(&self) -> bool {
        true
    }
}

impl<'de> Deserialize<'de> for NoObjects {
    fn deserialize<D: Deserializer<'de>>(_: D) -> Result<Self, D::Error> {
        Err(D::Error::custom("an object cannot contain objects"))
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EdgeFile {
    from: String,
    to: String,
    position: P3,
    width: f64,
    #[serde(default)]
    state: EdgeState,
}

impl<C: Children> From<NodeFile<C>> for Node {
    fn from(f: NodeFile<C>) -> Self {
        Self {
            id: f.id,
            tag: f.tag,
            position: f.position.0,
            size: f.size.map_or([0.0; 3], |s| s.0),
            affordances: f.affordances,
            description: f.description,
            embedding: f.embedding,
        }
    }
}

impl<C: Children + Default> From<&Node> for NodeFile<C> {
    fn from(n: &Node) -> Self {
        Self {
            id: n.id.clone(),
            tag: n.tag.clone(),
            position: P3(n.position),
            size: Some(P3(n.size)),
            affordances: n.affordances.clone(),
            description: n.description.clone(),
            embedding: n.embedding.clone(),
            objects: C::default(),
        }
    }
}

/// Reads a scene graph from the hierarchical JSON file `path`.
pub fn load_json(path: &Path) -> Result<SceneGraph, GraphFileError> {
    parse_json(&read_text(path)?, path)
}

/// Parses a scene graph from hierarchical JSON `text`; `file` names its source in errors.
pub fn parse_json(text: &str, file: &Path) -> Result<SceneGraph, GraphFileError> {
    let doc: SceneFile = parse(file, text)?;
    let at = |field: String| {
        move |e: GraphError| GraphFileError::new(file, field, FileErrorKind::Graph(e))
    };
    let mut root = Node::new(doc.root.id, "building", [0.0; 3]);
    if let Some(tag) = doc.root.tag {
        root.tag = tag;
    }
    let mut graph = SceneGraph::new(doc.scene, root).map_err(at("root".into()))?;
    for (fi, floor) in doc.root.floors.into_iter().enumerate() {
        let floor_path = format!("root.floors[{fi}]");
        let mut node = Node::new(
            floor.id,
            floor.tag.unwrap_or_else(|| "floor".into()),
            [0.0; 3],
        );
        node.position = floor.position.map_or([0.0; 3], |p| p.0);
        node.size = floor.size.map_or([0.0; 3], |s| s.0);
        let floor_id = node.id.clone();
        graph.add_floor(node).map_err(at(floor_path.clone()))?;
        for (ri, mut room) in floor.rooms.into_iter().enumerate() {
            let room_path = format!("{floor_path}.rooms[{ri}]");
            let room_id = room.id.clone();
            let objects = std::mem::take(&mut room.objects);
            graph
                .add_room(&floor_id, room.into())
                .map_err(at(room_path.clone()))?;
            for (oi, object) in objects.into_iter().enumerate() {
                graph
                    .add_object(&room_id, object.into())
                    .map_err(at(format!("{room_path}.objects[{oi}]")))?;
            }
        }
    }
    for (ei, e) in doc.edges.into_iter().enumerate() {
        let edge = Edge {
            from: e.from,
            to: e.to,
            position: e.position.0,
            width: e.width,
            state: e.state,
        };
        graph.add_edge(edge).map_err(at(format!("edges[{ei}]")))?;
    }
    Ok(graph)
}

/// The graph as pretty-printed hierarchical JSON.
pub fn to_json(graph: &SceneGraph) -> String {
    // The ids below come from the graph itself, so the child queries cannot fail.
    let root = graph.root();
    let floors = graph
        .floors()
        .map(|f| FloorFile {
            id: f.id.clone(),
            tag: Some(f.tag.clone()),
            position: Some(P3(f.position)),
            size: Some(P3(f.size)),
            rooms: graph
                .floor_rooms(&f.id)
                .unwrap_or_default()
                .into_iter()
                .map(|r| RoomFile {
                    objects: graph
                        .room_objects(&r.id)
                        .unwrap_or_default()
                        .into_iter()
                        .map(NodeFile::from)
                        .collect(),
                    ..r.into()
                })
                .collect(),
        })
        .collect();
    let doc = SceneFile {
        scene: graph.scene().to_owned(),
        root: RootFile {
            id: root.id.clone(),
            tag: Some(root.tag.clone()),
            floors,
        },
        edges: graph
            .edges()
            .iter()
            .map(|e| EdgeFile {
                from: e.from.clone(),
                to: e.to.clone(),
                position: P3(e.position),
                width: e.width,
                state: e.state,
            })
            .collect(),
    };
    // Plain structs of strings, numbers and sequences: serialising them cannot fail.
    serde_json::to_string_pretty(&doc).expect("scene graph JSON serialisation")
}

/// Writes the graph to `path` as hierarchical JSON.
pub fn save_json(graph: &SceneGraph, path: &Path) -> Result<(), GraphFileError> {
    std::fs::write(path, to_json(graph) + "\n")
        .map_err(|e| GraphFileError::new(path, "", FileErrorKind::Io(e)))
}

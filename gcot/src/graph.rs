//! The scene graph model: root → floors → rooms → objects, and the passages between rooms.
//!
//! This is the long-term memory 𝒢 of the paper's global replanning: GCOT distils a small
//! task-specific subgraph from it and the SayPlan baseline expands and contracts it. The
//! model holds only what both need — ids, tags, geometry, attributes, an optional
//! embedding and room connectivity — and knows nothing of embedders, language models or
//! wire formats.
//!
//! Coordinates are metres in a right-handed frame with z up. Nodes live in plain vectors
//! with one id → slot index, so memory is proportional to the graph and every lookup by id
//! is a hash lookup.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::error::GraphError;

/// A point or extent in metres, `[x, y, z]`, z up.
pub type Vec3 = [f64; 3];

/// One node of the graph: what it is, where it is and what can be done with it.
///
/// The same shape is used on every level; a root or floor usually leaves the attributes
/// empty.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Identifier, unique across the whole graph and non-empty; plans and failure
    /// feedback name nodes by it.
    pub id: String,
    /// Category, e.g. `"kitchen"` or `"sink"`; what a planner reasons with. Non-empty.
    pub tag: String,
    /// Centre in metres, z up.
    pub position: Vec3,
    /// Extent of the axis-aligned bounding box in metres (each ≥ 0; zero when unknown).
    pub size: Vec3,
    /// What the node affords, e.g. `["wash", "fill"]`; may be empty.
    pub affordances: Vec<String>,
    /// Free-text description; may be empty.
    pub description: String,
    /// Feature vector for similarity retrieval; all embeddings of one graph have the same
    /// length.
    pub embedding: Option<Vec<f32>>,
}

impl Node {
    /// A node with an id, a tag and a position, zero size and no attributes or embedding.
    pub fn new(id: impl Into<String>, tag: impl Into<String>, position: Vec3) -> Self {
        Self {
            id: id.into(),
            tag: tag.into(),
            position,
            size: [0.0; 3],
            affordances: Vec::new(),
            description: String::new(),
            embedding: None,
        }
    }
}

/// The level of a node in the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// The single top node (the building or site).
    Root,
    /// A floor (storey) of the root.
    Floor,
    /// A room (or corridor, hall) of a floor; rooms are what passages join.
    Room,
    /// An object in a room.
    Object,
}

impl NodeKind {
    /// Lower-case name of the level, as used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Root => "root",
            Self::Floor => "floor",
            Self::Room => "room",
            Self::Object => "object",
        }
    }
}

/// Whether a passage can be used. Failure feedback flips an edge to `Blocked` when the
/// robot finds the way shut, so later routes avoid it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeState {
    /// Passable.
    #[default]
    Open,
    /// Known to be impassable (closed door, obstacle).
    Blocked,
}

/// A passage (door, opening, stairs) between two rooms. Undirected: it is named by its
/// two rooms in either order, and there is at most one per pair of rooms.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// Id of one room.
    pub from: String,
    /// Id of the other room.
    pub to: String,
    /// Where the passage is crossed, metres.
    pub position: Vec3,
    /// Clear width of the passage in metres (> 0); routes can skip passages narrower than
    /// the robot.
    pub width: f64,
    /// Open or blocked.
    pub state: EdgeState,
}

impl Edge {
    /// An open passage between rooms `from` and `to` at `position` (m), `width` metres wide.
    pub fn new(from: impl Into<String>, to: impl Into<String>, position: Vec3, width: f64) -> Self {
        Self {
            from: from.into(),
            to: to.into(),
            position,
            width,
            state: EdgeState::Open,
        }
    }

    /// Whether this edge joins rooms `a` and `b` (in either order).
    pub fn joins(&self, a: &str, b: &str) -> bool {
        (self.from == a && self.to == b) || (self.from == b && self.to == a)
    }

    /// The room across the passage from `room`, or `None` if the edge does not touch it.
    pub fn other(&self, room: &str) -> Option<&str> {
        if self.from == room {
            Some(&self.to)
        } else if self.to == room {
            Some(&self.from)
        } else {
            None
        }
    }
}

/// Where a node is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Root,
    Floor(usize),
    Room(usize),
    Object(usize),
}

/// A room or object with the index of its parent (floor or room).
#[derive(Debug, Clone)]
struct Placed {
    node: Node,
    parent: usize,
}

/// A validated hierarchical scene graph with room connectivity.
///
/// Built with [`SceneGraph::new`] and the `add_*` methods (or by a loader), each of which
/// checks the model's rules, so a `SceneGraph` is always consistent: ids unique and
/// non-empty, tags non-empty, numbers finite, sizes ≥ 0, widths > 0, edges between two
/// distinct known rooms, embeddings of one length.
///
/// Two graphs are equal when they have the same scene name, the same nodes in the same
/// hierarchy (children in the same order under each parent) and the same edges in the
/// same order — what the JSON file records.
#[derive(Debug, Clone)]
pub struct SceneGraph {
    scene: String,
    root: Node,
    floors: Vec<Node>,
    rooms: Vec<Placed>,
    objects: Vec<Placed>,
    edges: Vec<Edge>,
    index: HashMap<String, Slot>,
    embedding_dim: Option<usize>,
}

impl SceneGraph {
    /// An empty graph of scene `scene` (a free name, e.g. `"home"`) with its root node.
    pub fn new(scene: impl Into<String>, root: Node) -> Result<Self, GraphError> {
        let mut graph = Self {
            scene: scene.into(),
            root: Node::new("", "", [0.0; 3]),
            floors: Vec::new(),
            rooms: Vec::new(),
            objects: Vec::new(),
            edges: Vec::new(),
            index: HashMap::new(),
            embedding_dim: None,
        };
        graph.admit(&root)?;
        graph.index.insert(root.id.clone(), Slot::Root);
        graph.root = root;
        Ok(graph)
    }

    /// Adds a floor under the root.
    pub fn add_floor(&mut self, floor: Node) -> Result<(), GraphError> {
        self.admit(&floor)?;
        self.index
            .insert(floor.id.clone(), Slot::Floor(self.floors.len()));
        self.floors.push(floor);
        Ok(())
    }

    /// Adds a room to floor `floor_id`.
    pub fn add_room(&mut self, floor_id: &str, room: Node) -> Result<(), GraphError> {
        let parent = self.floor_index(floor_id)?;
        self.admit(&room)?;
        self.index
            .insert(room.id.clone(), Slot::Room(self.rooms.len()));
        self.rooms.push(Placed { node: room, parent });
        Ok(())
    }

    /// Adds an object to room `room_id`.
    pub fn add_object(&mut self, room_id: &str, object: Node) -> Result<(), GraphError> {
        let parent = self.room_index(room_id)?;
        self.admit(&object)?;
        self.index
            .insert(object.id.clone(), Slot::Object(self.objects.len()));
        self.objects.push(Placed {
            node: object,
            parent,
        });
        Ok(())
    }

    /// Adds a passage between two distinct known rooms, with a finite position and a
    /// positive finite width; at most one edge per pair of rooms.
    pub fn add_edge(&mut self, edge: Edge) -> Result<(), GraphError> {
        self.room_index(&edge.from)?;
        self.room_index(&edge.to)?;
        let rooms = || [edge.from.clone(), edge.to.clone()];
        if edge.from == edge.to {
            return Err(GraphError::SelfEdge(edge.from.clone()));
        }
        if self.edge(&edge.from, &edge.to).is_some() {
            return Err(GraphError::DuplicateEdge(rooms()));
        }
        let id = format!("{}-{}", edge.from, edge.to);
        if !finite(&edge.position) {
            return Err(GraphError::NonFinite {
                id,
                field: "position",
            });
        }
        if !edge.width.is_finite() {
            return Err(GraphError::NonFinite { id, field: "width" });
        }
        if edge.width <= 0.0 {
            return Err(GraphError::NonPositiveWidth { rooms: rooms() });
        }
        self.edges.push(edge);
        Ok(())
    }

    /// Free name of the scene, e.g. `"home"`.
    pub fn scene(&self) -> &str {
        &self.scene
    }

    /// The root node.
    pub fn root(&self) -> &Node {
        &self.root
    }

    /// All floors, in insertion order.
    pub fn floors(&self) -> impl Iterator<Item = &Node> {
        self.floors.iter()
    }

    /// All rooms, in insertion order.
    pub fn rooms(&self) -> impl Iterator<Item = &Node> {
        self.rooms.iter().map(|r| &r.node)
    }

    /// All objects, in insertion order (a moved object keeps its place).
    pub fn objects(&self) -> impl Iterator<Item = &Node> {
        self.objects.iter().map(|o| &o.node)
    }

    /// All passages, in insertion order. Edges are never removed, so an index into this
    /// slice (as in [`Route::doors`](crate::Route::doors)) stays valid.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Length of the graph's embeddings, once one node has an embedding.
    pub fn embedding_dim(&self) -> Option<usize> {
        self.embedding_dim
    }

    /// The node with id `id`, on any level.
    pub fn node(&self, id: &str) -> Option<&Node> {
        Some(match *self.index.get(id)? {
            Slot::Root => &self.root,
            Slot::Floor(i) => &self.floors[i],
            Slot::Room(i) => &self.rooms[i].node,
            Slot::Object(i) => &self.objects[i].node,
        })
    }

    /// The level of node `id`.
    pub fn kind(&self, id: &str) -> Option<NodeKind> {
        Some(match self.index.get(id)? {
            Slot::Root => NodeKind::Root,
            Slot::Floor(_) => NodeKind::Floor,
            Slot::Room(_) => NodeKind::Room,
            Slot::Object(_) => NodeKind::Object,
        })
    }

    /// The rooms of floor `floor_id`, in insertion order.
    pub fn floor_rooms(&self, floor_id: &str) -> Result<Vec<&Node>, GraphError> {
        let f = self.floor_index(floor_id)?;
        Ok(children(&self.rooms, f))
    }

    /// The objects in room `room_id`, in insertion order.
    pub fn room_objects(&self, room_id: &str) -> Result<Vec<&Node>, GraphError> {
        let r = self.room_index(room_id)?;
        Ok(children(&self.objects, r))
    }

    /// The floor room `room_id` is on.
    pub fn room_floor(&self, room_id: &str) -> Result<&Node, GraphError> {
        let r = self.room_index(room_id)?;
        Ok(&self.floors[self.rooms[r].parent])
    }

    /// The room object `object_id` is in.
    pub fn object_room(&self, object_id: &str) -> Result<&Node, GraphError> {
        let o = self.object_index(object_id)?;
        Ok(&self.rooms[self.objects[o].parent].node)
    }

    /// The floor object `object_id` is on.
    pub fn object_floor(&self, object_id: &str) -> Result<&Node, GraphError> {
        let o = self.object_index(object_id)?;
        Ok(&self.floors[self.rooms[self.objects[o].parent].parent])
    }

    /// The rooms joined to room `room_id`, each with its passage (open or blocked).
    pub fn neighbours(&self, room_id: &str) -> Result<Vec<(&Node, &Edge)>, GraphError> {
        self.room_index(room_id)?;
        Ok(self
            .edges
            .iter()
            .filter_map(|e| {
                let other = e.other(room_id)?;
                Some((self.node(other)?, e))
            })
            .collect())
    }

    /// The passage between rooms `a` and `b` (in either order), if any.
    pub fn edge(&self, a: &str, b: &str) -> Option<&Edge> {
        self.edges.iter().find(|e| e.joins(a, b))
    }

    /// Sets the state of the passage between rooms `a` and `b`: failure feedback marks
    /// it [`EdgeState::Blocked`], a later observation may open it again.
    pub fn set_edge_state(&mut self, a: &str, b: &str, state: EdgeState) -> Result<(), GraphError> {
        self.room_index(a)?;
        self.room_index(b)?;
        let edge = self
            .edges
            .iter_mut()
            .find(|e| e.joins(a, b))
            .ok_or_else(|| GraphError::NoEdge([a.to_owned(), b.to_owned()]))?;
        edge.state = state;
        Ok(())
    }

    /// Removes object `object_id` (e.g. it was not found where the graph said) and
    /// returns it.
    pub fn remove_object(&mut self, object_id: &str) -> Result<Node, GraphError> {
        let o = self.object_index(object_id)?;
        let removed = self.objects.remove(o);
        self.index.remove(object_id);
        for (i, later) in self.objects.iter().enumerate().skip(o) {
            self.index.insert(later.node.id.clone(), Slot::Object(i));
        }
        Ok(removed.node)
    }

    /// Moves object `object_id` to room `room_id` at `position` (m), e.g. when it was
    /// seen somewhere else.
    pub fn move_object(
        &mut self,
        object_id: &str,
        room_id: &str,
        position: Vec3,
    ) -> Result<(), GraphError> {
        let o = self.object_index(object_id)?;
        let r = self.room_index(room_id)?;
        if !finite(&position) {
            return Err(GraphError::NonFinite {
                id: object_id.to_owned(),
                field: "position",
            });
        }
        let object = &mut self.objects[o];
        object.parent = r;
        object.node.position = position;
        Ok(())
    }

    /// Index of room `id` in the room list, for the route search.
    pub(crate) fn room_index(&self, id: &str) -> Result<usize, GraphError> {
        match self.slot(id)? {
            Slot::Room(i) => Ok(i),
            _ => Err(wrong_kind(id, NodeKind::Room)),
        }
    }

    /// The room at index `i` of the room list.
    pub(crate) fn room_at(&self, i: usize) -> &Node {
        &self.rooms[i].node
    }

    fn floor_index(&self, id: &str) -> Result<usize, GraphError> {
        match self.slot(id)? {
            Slot::Floor(i) => Ok(i),
            _ => Err(wrong_kind(id, NodeKind::Floor)),
        }
    }

    fn object_index(&self, id: &str) -> Result<usize, GraphError> {
        match self.slot(id)? {
            Slot::Object(i) => Ok(i),
            _ => Err(wrong_kind(id, NodeKind::Object)),
        }
    }

    fn slot(&self, id: &str) -> Result<Slot, GraphError> {
        self.index
            .get(id)
            .copied()
            .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))
    }

    /// Checks `node` against the model's rules before it is inserted, and fixes the
    /// graph's embedding length at the first embedding.
    fn admit(&mut self, node: &Node) -> Result<(), GraphError> {
        let id = || node.id.clone();
        if node.id.is_empty() {
            return Err(GraphError::EmptyId);
        }
        if self.index.contains_key(&node.id) {
            return Err(GraphError::DuplicateId(id()));
        }
        if node.tag.trim().is_empty() {
            return Err(GraphError::EmptyTag { id: id() });
        }
        for (field, v) in [("position", &node.position), ("size", &node.size)] {
            if !finite(v) {
                return Err(GraphError::NonFinite { id: id(), field });
            }
        }
        if node.size.iter().any(|&s| s < 0.0) {
            return Err(GraphError::NegativeSize { id: id() });
        }
        if let Some(e) = &node.embedding {
            if e.is_empty() {
                return Err(GraphError::EmptyEmbedding { id: id() });
            }
            if !e.iter().all(|x| x.is_finite()) {
                return Err(GraphError::NonFinite {
                    id: id(),
                    field: "embedding",
                });
            }
            match self.embedding_dim {
                Some(expected) if expected != e.len() => {
                    return Err(GraphError::EmbeddingDim {
                        id: id(),
                        expected,
                        found: e.len(),
                    });
                }
                _ => self.embedding_dim = Some(e.len()),
            }
        }
        Ok(())
    }
}

impl PartialEq for SceneGraph {
    fn eq(&self, other: &Self) -> bool {
        self.scene == other.scene
            && self.root == other.root
            && self.edges == other.edges
            && self.floors.len() == other.floors.len()
            && self.rooms.len() == other.rooms.len()
            && self.objects.len() == other.objects.len()
            && self.tree().eq(other.tree())
    }
}

impl SceneGraph {
    /// Floors, rooms and objects in pre-order, each with its level.
    fn tree(&self) -> impl Iterator<Item = (NodeKind, &Node)> {
        (0..self.floors.len()).flat_map(move |f| {
            let rooms = (0..self.rooms.len()).filter(move |&r| self.rooms[r].parent == f);
            std::iter::once((NodeKind::Floor, &self.floors[f])).chain(rooms.flat_map(move |r| {
                let objects = children(&self.objects, r).into_iter();
                std::iter::once((NodeKind::Room, &self.rooms[r].node))
                    .chain(objects.map(|o| (NodeKind::Object, o)))
            }))
        })
    }
}

fn children(list: &[Placed], parent: usize) -> Vec<&Node> {
    list.iter()
        .filter(|p| p.parent == parent)
        .map(|p| &p.node)
        .collect()
}

fn wrong_kind(id: &str, expected: NodeKind) -> GraphError {
    GraphError::WrongKind {
        id: id.to_owned(),
        expected: expected.name(),
    }
}

/// Whether every component of `v` is finite.
pub(crate) fn finite(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

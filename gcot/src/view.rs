//! What of the scene graph a language model is shown, and the one text form it is shown in.
//!
//! Every planner of this crate — GCOT over its distilled graph 𝒢̂, SayPlan over its
//! collapsed graph with rooms expanded and contracted, and the full-graph reference the
//! token ratio (RGTR) is measured against — puts the graph into its prompt through
//! [`GraphView::render`]. A token count therefore compares the graph information each
//! method sends, never two serialisers.
//!
//! A [`GraphView`] is a set of node ids closed upward (an object brings its room and
//! floor, every view has the root) plus whether rooms report how many of their objects
//! are left out. It shows the passages whose two rooms are both shown.
//!
//! The text is one line per node in the graph's own order — the root, then each floor
//! followed by its rooms, each room followed by its objects (indented one space), in
//! insertion order — and then the passages in insertion order, so the same graph and
//! view always give the same text. The kettle, the bathroom sink and the corridor of
//! `home.json`, with object counts, once the bathroom door was found blocked:
//!
//! ```text
//! scene home: house[building]
//! floor ground_floor[floor]
//! room kitchen[kitchen] (2,2,1.3) 7 more objects
//!  kettle[kettle] (1,0.3,1) affords boil
//! room corridor[corridor] (5,5,1.3) 2 objects
//! room bathroom[bathroom] (7.5,1.5,1.3) 3 more objects
//!  bathroom_sink[sink] (7,0.3,0.9) affords wash
//! passages
//!  kitchen~corridor (4,2,1) 0.9 open
//!  corridor~bathroom (6,1.5,1) 0.8 blocked
//! ```
//!
//! Nodes are written `id[tag]`, the notation the paper uses, with the centre of rooms
//! and objects rounded to 0.1 m, then their affordances and description when they have
//! any. Passage widths keep 0.01 m, as they are compared with the robot's width. Numbers
//! drop trailing zeros. Floor centres, sizes and embeddings are left out: plans name
//! nodes and rooms, and the route between rooms is computed, not reasoned. A prompt
//! explains the format once, in its instructions, with [`GRAPH_FORMAT`]; that sentence
//! is the same for every method and is not counted as graph text.

use std::collections::BTreeSet;
use std::fmt::Write as _;

use crate::error::GraphError;
use crate::graph::{Edge, EdgeState, Node, NodeKind, SceneGraph, Vec3};

/// How [`GraphView::render`] writes a graph, for a prompt's instructions.
pub const GRAPH_FORMAT: &str = "The scene graph has one line per node: the scene and its root, \
then each floor followed by its rooms (`room ...`), each room followed by its objects \
(indented). A node is written id[tag], then its centre (x,y,z) in metres with z up, what \
it affords and its description in quotes; a room line may end with how many of its \
objects are not shown. Under `passages`, each line is a door or opening between two shown \
rooms: room~room, its position (x,y,z), its clear width in metres, and open or blocked.";

/// A part of a scene graph as shown to a language model: the included node ids, always
/// closed upward, and whether rooms count the objects left out.
///
/// Built from the graph it views; [`render`](Self::render) writes it against the graph
/// as it is at that moment, so a view stays usable when failure feedback changes the
/// graph: an id whose node was removed is skipped, an included object that was moved
/// brings its new room and floor, a passage shows its current state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GraphView {
    /// Included ids, closed upward: each object's room and floor, each room's floor, and
    /// the root.
    ids: BTreeSet<String>,
    /// Whether a room line says how many of the room's objects are not shown.
    object_counts: bool,
}

/// One node of a view in text order; for a room, how many of its objects are shown and
/// how many left out (both zero on other levels).
struct Line<'g> {
    kind: NodeKind,
    node: &'g Node,
    shown: usize,
    hidden: usize,
}

impl GraphView {
    /// Every node of `graph`: what the full-graph reference sends.
    pub fn full(graph: &SceneGraph) -> Self {
        let ids = std::iter::once(graph.root())
            .chain(graph.floors())
            .chain(graph.rooms())
            .chain(graph.objects())
            .map(|n| n.id.clone())
            .collect();
        Self {
            ids,
            object_counts: false,
        }
    }

    /// Floors and rooms only, each room with the number of its objects: the graph
    /// SayPlan starts its search from.
    pub fn collapsed(graph: &SceneGraph) -> Self {
        let ids = std::iter::once(graph.root())
            .chain(graph.floors())
            .chain(graph.rooms())
            .map(|n| n.id.clone())
            .collect();
        Self {
            ids,
            object_counts: true,
        }
    }

    /// Nodes `ids` (of any level) and their ancestors, without object counts: a
    /// distilled graph 𝒢̂. Fails on an id the graph does not have.
    pub fn subset<I, S>(graph: &SceneGraph, ids: I) -> Result<Self, GraphError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let mut view = Self {
            ids: BTreeSet::from([graph.root().id.clone()]),
            object_counts: false,
        };
        for id in ids {
            view.insert(graph, id.as_ref())?;
        }
        Ok(view)
    }

    /// The same view with room object counts switched on or off.
    pub fn with_object_counts(mut self, on: bool) -> Self {
        self.object_counts = on;
        self
    }

    /// Whether room lines say how many of the room's objects are not shown.
    pub fn object_counts(&self) -> bool {
        self.object_counts
    }

    /// Adds node `id` of `graph` with its ancestors. Fails on an unknown id.
    pub fn insert(&mut self, graph: &SceneGraph, id: &str) -> Result<(), GraphError> {
        let kind = graph
            .kind(id)
            .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
        let ancestors = match kind {
            NodeKind::Root => vec![],
            NodeKind::Floor => vec![graph.root()],
            NodeKind::Room => vec![graph.root(), graph.room_floor(id)?],
            NodeKind::Object => vec![
                graph.root(),
                graph.object_floor(id)?,
                graph.object_room(id)?,
            ],
        };
        self.ids.extend(ancestors.into_iter().map(|n| n.id.clone()));
        self.ids.insert(id.to_owned());
        Ok(())
    }

    /// SayPlan's `expand(room)`: adds room `room_id` (with its floor) and all its
    /// objects. Fails unless `room_id` is a room of `graph`.
    pub fn expand(&mut self, graph: &SceneGraph, room_id: &str) -> Result<(), GraphError> {
        let objects = graph.room_objects(room_id)?;
        self.insert(graph, room_id)?;
        self.ids.extend(objects.into_iter().map(|o| o.id.clone()));
        Ok(())
    }

    /// SayPlan's `contract(room)`: removes all objects of room `room_id`; the room
    /// stays. Fails unless `room_id` is a room of `graph`.
    pub fn contract(&mut self, graph: &SceneGraph, room_id: &str) -> Result<(), GraphError> {
        for object in graph.room_objects(room_id)? {
            self.ids.remove(&object.id);
        }
        Ok(())
    }

    /// Whether node `id` is included.
    pub fn contains(&self, id: &str) -> bool {
        self.ids.contains(id)
    }

    /// The included ids, sorted.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.ids.iter().map(String::as_str)
    }

    /// The nodes of `graph` this view shows, in text order (root, then each floor
    /// followed by its rooms, each room followed by its objects).
    pub fn nodes<'g>(&self, graph: &'g SceneGraph) -> Vec<&'g Node> {
        self.lines(graph).into_iter().map(|l| l.node).collect()
    }

    /// The passages of `graph` this view shows: those whose two rooms are both shown,
    /// in insertion order.
    pub fn edges<'g>(&self, graph: &'g SceneGraph) -> Vec<&'g Edge> {
        let lines = self.lines(graph);
        shown_edges(graph, &lines)
    }

    /// The prompt text of this view of `graph` (format in the [module docs](self)),
    /// ending with a newline.
    pub fn render(&self, graph: &SceneGraph) -> String {
        let lines = self.lines(graph);
        let mut out = String::new();
        for line in &lines {
            let node = line.node;
            match line.kind {
                NodeKind::Root => {
                    let _ = write!(
                        out,
                        "scene {}: {}[{}]",
                        one_line(graph.scene()),
                        node.id,
                        one_line(&node.tag)
                    );
                }
                NodeKind::Floor => node_line(&mut out, "floor ", node, None),
                NodeKind::Room => {
                    node_line(&mut out, "room ", node, Some(&node.position));
                    if self.object_counts && line.hidden > 0 {
                        let more = if line.shown > 0 { " more" } else { "" };
                        let plural = if line.hidden == 1 { "" } else { "s" };
                        let _ = write!(out, " {}{more} object{plural}", line.hidden);
                    }
                }
                NodeKind::Object => node_line(&mut out, " ", node, Some(&node.position)),
            }
            out.push('\n');
        }
        let edges = shown_edges(graph, &lines);
        if !edges.is_empty() {
            out.push_str("passages\n");
            for e in edges {
                let state = match e.state {
                    EdgeState::Open => "open",
                    EdgeState::Blocked => "blocked",
                };
                let _ = writeln!(
                    out,
                    " {}~{} {} {} {state}",
                    e.from,
                    e.to,
                    position(&e.position),
                    metres(e.width, 2)
                );
            }
        }
        out
    }

    /// The shown nodes in text order. A floor is shown when included or when one of its
    /// rooms is; a room when included or when one of its objects is.
    fn lines<'g>(&self, graph: &'g SceneGraph) -> Vec<Line<'g>> {
        let mut lines = vec![Line {
            kind: NodeKind::Root,
            node: graph.root(),
            shown: 0,
            hidden: 0,
        }];
        for floor in graph.floors() {
            let mut floor_lines = Vec::new();
            for room in graph.floor_rooms(&floor.id).into_iter().flatten() {
                let objects = graph.room_objects(&room.id).unwrap_or_default();
                let shown: Vec<_> = objects.iter().filter(|o| self.contains(&o.id)).collect();
                if shown.is_empty() && !self.contains(&room.id) {
                    continue;
                }
                floor_lines.push(Line {
                    kind: NodeKind::Room,
                    node: room,
                    shown: shown.len(),
                    hidden: objects.len() - shown.len(),
                });
                floor_lines.extend(shown.into_iter().map(|&node| Line {
                    kind: NodeKind::Object,
                    node,
                    shown: 0,
                    hidden: 0,
                }));
            }
            if floor_lines.is_empty() && !self.contains(&floor.id) {
                continue;
            }
            lines.push(Line {
                kind: NodeKind::Floor,
                node: floor,
                shown: 0,
                hidden: 0,
            });
            lines.append(&mut floor_lines);
        }
        lines
    }
}

/// The passages of `graph` between two rooms among `lines`, in insertion order.
fn shown_edges<'g>(graph: &'g SceneGraph, lines: &[Line<'_>]) -> Vec<&'g Edge> {
    let rooms: BTreeSet<&str> = lines
        .iter()
        .filter(|l| l.kind == NodeKind::Room)
        .map(|l| l.node.id.as_str())
        .collect();
    graph
        .edges()
        .iter()
        .filter(|e| rooms.contains(e.from.as_str()) && rooms.contains(e.to.as_str()))
        .collect()
}

/// Writes `prefix`, `id[tag]`, `at` (a position, if given) and, when present, the
/// affordances and the quoted description of `node`.
fn node_line(out: &mut String, prefix: &str, node: &Node, at: Option<&Vec3>) {
    let _ = write!(out, "{prefix}{}[{}]", node.id, one_line(&node.tag));
    if let Some(p) = at {
        let _ = write!(out, " {}", position(p));
    }
    if !node.affordances.is_empty() {
        let affordances: Vec<_> = node.affordances.iter().map(|a| one_line(a)).collect();
        let _ = write!(out, " affords {}", affordances.join(","));
    }
    if !node.description.trim().is_empty() {
        let _ = write!(
            out,
            " \"{}\"",
            one_line(&node.description).replace('"', "'")
        );
    }
}

/// `(x,y,z)` in metres rounded to 0.1 m ([`metres`]).
fn position(p: &Vec3) -> String {
    let [x, y, z] = p.map(|v| metres(v, 1));
    format!("({x},{y},{z})")
}

/// `v` rounded to `places` decimals, without trailing zeros or a negative zero: `2`,
/// `0.4`, `-1.5`, `0.75`; fewer characters, and so fewer tokens, than fixed decimals.
fn metres(v: f64, places: u32) -> String {
    let scale = 10_i64.pow(places);
    let n = (v * scale as f64).round() as i64;
    let sign = if n < 0 { "-" } else { "" };
    let (whole, frac) = (n.abs() / scale, n.abs() % scale);
    if frac == 0 {
        return format!("{sign}{whole}");
    }
    let digits = format!("{frac:0width$}", width = places as usize);
    format!("{sign}{whole}.{}", digits.trim_end_matches('0'))
}

/// `s` on one line: runs of whitespace (newlines included) become one space.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

//! Element_Feature: the semantic attributes of a node as one short text.
//!
//! GCOT (Section IV-B of the SERP paper) describes every retrieved element by its
//! semantic attributes — category, room, spatial context — before it selects the elements
//! of the distilled graph 𝒢̂. This module writes those attributes as a single line per
//! node; the same line is embedded for retrieval ([`crate::retrieve`]) and shown to the
//! reasoner, so what is matched is what is read.
//!
//! The text is deterministic: it depends only on the graph (insertion order breaks every
//! tie), never on hashing order or the clock. Its parts, separated by `"; "`, are:
//!
//! - objects: `id (tag) in room (room tag) on floor`, what it stands on and what stands
//!   on it, the [`NEAR_OBJECTS`] nearest other objects of the same room (by tag), its
//!   affordances and its description;
//! - rooms: `id (tag) on floor`, the tags of the objects it contains, the rooms its
//!   passages lead to (marked `blocked` when feedback closed them), its own affordances
//!   and description;
//! - floors and the root: their rooms or floors.
//!
//! The `(tag)` is left out when it only repeats the id (`kitchen`, `living_room`).

use crate::error::GraphError;
use crate::graph::{EdgeState, Node, NodeKind, SceneGraph};

/// How many of the nearest other objects in the same room an object's text names.
pub const NEAR_OBJECTS: usize = 3;

/// Vertical gap in metres within which an object's bottom counts as resting on another
/// object's top (and horizontal slack, in metres, beyond the supporting footprint).
pub const ON_TOLERANCE: f64 = 0.05;

/// The feature text of node `id` (any level); see the [module docs](self) for its parts.
///
/// Errors: [`GraphError::UnknownNode`] when no node has this id.
pub fn feature_text(graph: &SceneGraph, id: &str) -> Result<String, GraphError> {
    let kind = graph
        .kind(id)
        .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
    match kind {
        NodeKind::Root => Ok(root_text(graph)),
        NodeKind::Floor => floor_text(graph, id),
        NodeKind::Room => room_text(graph, id),
        NodeKind::Object => object_text(graph, id),
    }
}

/// The short form of node `id`'s attributes that a selection is shown: category and
/// spatial context only — `id (tag) in room (room tag) on floor; affords …` for an
/// object, `id (tag) on floor; affords …` for a room. The full [`feature_text`] is what
/// retrieval embeds; this line keeps the graph tokens of a selection small.
///
/// Errors: [`GraphError::UnknownNode`]; floors and the root have no short form and get
/// their full text.
pub fn element_line(graph: &SceneGraph, id: &str) -> Result<String, GraphError> {
    let node = graph
        .node(id)
        .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
    let place = match graph.kind(id) {
        Some(NodeKind::Object) => {
            let room = graph.object_room(id)?;
            format!(
                "{} in {} on {}",
                head(node),
                head(room),
                graph.room_floor(&room.id)?.id
            )
        }
        Some(NodeKind::Room) => format!("{} on {}", head(node), graph.room_floor(id)?.id),
        _ => return feature_text(graph, id),
    };
    Ok(join_parts(vec![
        place,
        list("affords", &strs(&node.affordances)),
    ]))
}

fn root_text(graph: &SceneGraph) -> String {
    let floors: Vec<&str> = graph.floors().map(|f| f.id.as_str()).collect();
    join_parts(vec![head(graph.root()), list("floors", &floors)])
}

fn floor_text(graph: &SceneGraph, id: &str) -> Result<String, GraphError> {
    let floor = graph
        .node(id)
        .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
    let rooms: Vec<&str> = graph
        .floor_rooms(id)?
        .into_iter()
        .map(|r| r.id.as_str())
        .collect();
    Ok(join_parts(vec![
        format!("{} in {}", head(floor), graph.root().id),
        list("rooms", &rooms),
    ]))
}

fn room_text(graph: &SceneGraph, id: &str) -> Result<String, GraphError> {
    let room = graph
        .node(id)
        .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
    let floor = graph.room_floor(id)?;
    let mut contents: Vec<&str> = Vec::new();
    for object in graph.room_objects(id)? {
        if !contents.contains(&object.tag.as_str()) {
            contents.push(&object.tag);
        }
    }
    let doors: Vec<String> = graph
        .neighbours(id)?
        .into_iter()
        .map(|(other, edge)| match edge.state {
            EdgeState::Open => other.id.clone(),
            EdgeState::Blocked => format!("{} (blocked)", other.id),
        })
        .collect();
    let doors: Vec<&str> = doors.iter().map(String::as_str).collect();
    Ok(join_parts(vec![
        format!("{} on {}", head(room), floor.id),
        list("contains", &contents),
        list("doors to", &doors),
        list("affords", &strs(&room.affordances)),
        room.description.trim().to_owned(),
    ]))
}

fn object_text(graph: &SceneGraph, id: &str) -> Result<String, GraphError> {
    let object = graph
        .node(id)
        .ok_or_else(|| GraphError::UnknownNode(id.to_owned()))?;
    let room = graph.object_room(id)?;
    let floor = graph.room_floor(&room.id)?;
    let others: Vec<&Node> = graph
        .room_objects(&room.id)?
        .into_iter()
        .filter(|o| o.id != object.id)
        .collect();

    let on: Vec<&Node> = others
        .iter()
        .copied()
        .filter(|o| rests_on(object, o))
        .collect();
    let under: Vec<&Node> = others
        .iter()
        .copied()
        .filter(|o| rests_on(o, object))
        .collect();
    let mut near: Vec<(f64, &Node)> = others
        .iter()
        .copied()
        .filter(|o| !on.contains(o) && !under.contains(o))
        .map(|o| (distance(object, o), o))
        .collect();
    // Stable sort: equal distances keep the room's insertion order.
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut near_tags: Vec<&str> = Vec::new();
    for (_, o) in near.into_iter().take(NEAR_OBJECTS) {
        if !near_tags.contains(&o.tag.as_str()) {
            near_tags.push(&o.tag);
        }
    }
    let tags = |nodes: &[&Node]| -> Vec<String> { nodes.iter().map(|n| n.tag.clone()).collect() };

    Ok(join_parts(vec![
        format!("{} in {} on {}", head(object), head(room), floor.id),
        list("on", &strs(&tags(&on))),
        list("under", &strs(&tags(&under))),
        list("near", &near_tags),
        list("affords", &strs(&object.affordances)),
        object.description.trim().to_owned(),
    ]))
}

/// `id (tag)`, or just `id` when the tag only repeats it (underscores read as spaces).
fn head(node: &Node) -> String {
    if node.id.replace('_', " ") == node.tag.trim() {
        node.id.clone()
    } else {
        format!("{} ({})", node.id, node.tag.trim())
    }
}

/// `"label a, b, c"`, or the empty string for an empty list.
fn list(label: &str, items: &[&str]) -> String {
    if items.is_empty() {
        String::new()
    } else {
        format!("{label} {}", items.join(", "))
    }
}

fn strs(items: &[String]) -> Vec<&str> {
    items.iter().map(String::as_str).collect()
}

/// The non-empty parts joined by `"; "`.
fn join_parts(parts: Vec<String>) -> String {
    parts
        .into_iter()
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Whether `top` rests on `base`: `top`'s bottom face is within [`ON_TOLERANCE`] of
/// `base`'s top face and `top`'s centre lies over `base`'s footprint (plus the same slack).
/// A base of unknown (zero) footprint supports nothing.
fn rests_on(top: &Node, base: &Node) -> bool {
    if base.size[0] <= 0.0 || base.size[1] <= 0.0 {
        return false;
    }
    let bottom = top.position[2] - top.size[2] / 2.0;
    let base_top = base.position[2] + base.size[2] / 2.0;
    let over = (0..2).all(|axis| {
        (top.position[axis] - base.position[axis]).abs() <= base.size[axis] / 2.0 + ON_TOLERANCE
    });
    over && (bottom - base_top).abs() <= ON_TOLERANCE
}

/// Distance between the centres of two nodes, metres.
fn distance(a: &Node, b: &Node) -> f64 {
    (0..3)
        .map(|i| (a.position[i] - b.position[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table with a cup on it and a chair beside it, in one room of one floor.
    fn table_room() -> SceneGraph {
        let mut g = SceneGraph::new("t", Node::new("site", "building", [0.0; 3])).unwrap();
        g.add_floor(Node::new("f0", "floor", [0.0; 3])).unwrap();
        g.add_room("f0", Node::new("dining_room", "dining room", [0.0; 3]))
            .unwrap();
        let mut table = Node::new("table", "table", [0.0, 0.0, 0.7]);
        table.size = [1.0, 1.0, 0.1];
        let mut cup = Node::new("cup", "cup", [0.2, 0.1, 0.8]);
        cup.size = [0.1, 0.1, 0.1];
        let mut chair = Node::new("chair", "chair", [0.0, 0.9, 0.45]);
        chair.size = [0.5, 0.5, 0.9];
        for o in [table, cup, chair] {
            g.add_object("dining_room", o).unwrap();
        }
        g
    }

    #[test]
    fn on_and_under_come_from_positions_and_sizes() {
        let g = table_room();
        assert_eq!(
            feature_text(&g, "cup").unwrap(),
            "cup in dining_room on f0; on table; near chair"
        );
        assert_eq!(
            feature_text(&g, "table").unwrap(),
            "table in dining_room on f0; under cup; near chair"
        );
        assert_eq!(
            feature_text(&g, "dining_room").unwrap(),
            "dining_room on f0; contains table, cup, chair"
        );
        assert_eq!(
            feature_text(&g, "f0").unwrap(),
            "f0 (floor) in site; rooms dining_room"
        );
        assert_eq!(
            feature_text(&g, "site").unwrap(),
            "site (building); floors f0"
        );
    }

    #[test]
    fn an_unknown_id_is_an_error() {
        assert_eq!(
            feature_text(&table_room(), "sofa"),
            Err(GraphError::UnknownNode("sofa".into()))
        );
    }
}

//! From the nodes a planner chose to a plan the robot can drive: `goto` steps with the
//! passages to cross, checked against the graph.
//!
//! GCOT and SayPlan both end with node ids to visit, per goal. [`assemble`] turns them
//! into [`PlanStep`]s — each target's recorded centre and the door positions of the
//! shortest open route to it ([`SceneGraph::route`]) — and refuses a plan that names a
//! node the graph does not have, a floor or the root, or a room no open passage leads
//! to. That check is SayPlan's "scene graph simulator" feedback and GCOT's plannability
//! test, and it is why no plan leaving this crate names an unknown node.

use serp_gcot_api::{PlanStep, Point, TargetKind};

use crate::graph::{NodeKind, SceneGraph};

/// The nodes chosen for one goal, in visiting order.
#[derive(Debug, Clone, PartialEq)]
pub struct Visits {
    /// Index of the goal (sub-task).
    pub subtask: usize,
    /// Ids of rooms and objects to visit, in order.
    pub ids: Vec<String>,
}

/// Why chosen nodes do not make a plan, in words for the reasoner's next attempt.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Infeasible(pub String);

impl std::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The plan visiting `visits` in order from room `start_room`, through open passages at
/// least `robot_width` metres wide (`None`: any width).
///
/// Errors: an id that is not a room or object of `graph`, a goal with no node, or a room
/// that cannot be reached from where the previous step ends.
pub fn assemble(
    graph: &SceneGraph,
    start_room: &str,
    visits: &[Visits],
    robot_width: Option<f64>,
) -> Result<Vec<PlanStep>, Infeasible> {
    let mut here = start_room.to_owned();
    let mut steps = Vec::new();
    for goal in visits {
        if goal.ids.is_empty() {
            return Err(Infeasible(format!(
                "goal {} visits nothing",
                goal.subtask + 1
            )));
        }
        for id in &goal.ids {
            let (kind, room) = target(graph, id)?;
            let route = graph
                .route(&here, &room, robot_width)
                .map_err(|e| Infeasible(e.to_string()))?
                .ok_or_else(|| {
                    Infeasible(format!(
                        "{id} is in {room}, which no open passage leads to from {here}"
                    ))
                })?;
            let via = doors(&route.waypoints);
            let node = graph
                .node(id)
                .ok_or_else(|| Infeasible(format!("{id} is not in the graph")))?;
            steps.push(PlanStep {
                action: "goto".to_owned(),
                id: id.clone(),
                tag: node.tag.clone(),
                kind,
                position: node.position,
                via,
                subtask: goal.subtask,
            });
            here = room;
        }
    }
    Ok(steps)
}

/// Whether `id` is a room or an object, and the room the robot must be in to reach it.
fn target(graph: &SceneGraph, id: &str) -> Result<(TargetKind, String), Infeasible> {
    match graph.kind(id) {
        Some(NodeKind::Room) => Ok((TargetKind::Room, id.to_owned())),
        Some(NodeKind::Object) => graph
            .object_room(id)
            .map(|room| (TargetKind::Object, room.id.clone()))
            .map_err(|e| Infeasible(e.to_string())),
        Some(kind) => Err(Infeasible(format!(
            "{id} is a {}, not a room or object",
            kind.name()
        ))),
        None => Err(Infeasible(format!("{id} is not in the graph"))),
    }
}

/// The door positions of a route's waypoints (its first and last points are room
/// centres).
fn doors(waypoints: &[Point]) -> Vec<Point> {
    match waypoints.len() {
        0..=2 => Vec::new(),
        n => waypoints[1..n - 1].to_vec(),
    }
}

/// The plan in the paper's notation: `[goto(room_6[kitchen]), goto(object_0_6_52[sink])]`.
pub fn plan_text(steps: &[PlanStep]) -> String {
    let parts: Vec<String> = steps.iter().map(PlanStep::notation).collect();
    format!("[{}]", parts.join(", "))
}

/// The room of `graph` the point `at` (metres) lies in: the smallest room whose box holds
/// it (within half a metre of its floor height), else the room with the nearest centre.
/// `None` only for a graph without rooms.
pub fn room_at(graph: &SceneGraph, at: Point) -> Option<String> {
    let inside = |p: &[f64; 3], s: &[f64; 3]| {
        (at[0] - p[0]).abs() <= s[0] / 2.0
            && (at[1] - p[1]).abs() <= s[1] / 2.0
            && at[2] >= p[2] - s[2] / 2.0 - 0.5
            && at[2] <= p[2] + s[2] / 2.0
    };
    let holding = graph
        .rooms()
        .filter(|r| inside(&r.position, &r.size))
        .min_by(|a, b| (a.size[0] * a.size[1]).total_cmp(&(b.size[0] * b.size[1])));
    let nearest = || {
        graph
            .rooms()
            .min_by(|a, b| distance(a.position, at).total_cmp(&distance(b.position, at)))
    };
    holding.or_else(nearest).map(|r| r.id.clone())
}

/// Straight-line distance between two points, metres.
pub(crate) fn distance(a: Point, b: Point) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::EdgeState;
    use crate::load::json::load_json;
    use std::path::Path;

    fn home() -> SceneGraph {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/home.json");
        load_json(&path).expect("the home fixture loads")
    }

    fn visits(subtask: usize, ids: &[&str]) -> Visits {
        Visits {
            subtask,
            ids: ids.iter().map(|s| s.to_string()).collect(),
        }
    }

    #[test]
    fn steps_carry_positions_and_the_doors_on_the_way() {
        let g = home();
        let steps = assemble(
            &g,
            "kitchen",
            &[
                visits(0, &["bathroom", "bathroom_sink"]),
                visits(1, &["bed_1"]),
            ],
            Some(0.5),
        )
        .unwrap();
        assert_eq!(
            plan_text(&steps),
            "[goto(bathroom[bathroom]), goto(bathroom_sink[sink]), goto(bed_1[bed])]"
        );
        // kitchen → corridor → bathroom crosses two doors; the sink is in the same room.
        let kitchen_corridor = g.edge("kitchen", "corridor").unwrap().position;
        let corridor_bathroom = g.edge("corridor", "bathroom").unwrap().position;
        assert_eq!(steps[0].via, vec![kitchen_corridor, corridor_bathroom]);
        assert!(steps[1].via.is_empty());
        assert_eq!(steps[1].position, g.node("bathroom_sink").unwrap().position);
        assert_eq!((steps[1].subtask, steps[2].subtask), (0, 1));
        assert_eq!(steps[2].kind, TargetKind::Object);
    }

    #[test]
    fn unknown_nodes_floors_and_unreachable_rooms_are_refused() {
        let mut g = home();
        let refuse = |g: &SceneGraph, ids: &[&str]| {
            assemble(g, "kitchen", &[visits(0, ids)], None)
                .unwrap_err()
                .0
        };
        assert!(refuse(&g, &["sink_42"]).contains("not in the graph"));
        assert!(refuse(&g, &["ground_floor"]).contains("floor"));
        assert!(refuse(&g, &[]).contains("visits nothing"));
        g.set_edge_state("corridor", "bathroom", EdgeState::Blocked)
            .unwrap();
        let why = refuse(&g, &["bathroom_sink"]);
        assert!(why.contains("no open passage"), "{why}");
    }

    #[test]
    fn a_point_lies_in_the_room_whose_box_holds_it() {
        let g = home();
        assert_eq!(room_at(&g, [1.0, 1.0, 0.0]).as_deref(), Some("kitchen"));
        assert_eq!(room_at(&g, [12.0, 8.0, 0.2]).as_deref(), Some("study"));
        // Outside every room: the nearest centre.
        assert_eq!(room_at(&g, [-3.0, 1.5, 0.0]).as_deref(), Some("kitchen"));
    }
}

//! Shortest room-to-room routes through the passages of a [`SceneGraph`].
//!
//! The planner turns a task plan ("go to the kitchen, then the bedroom") into goals; this
//! search says which doors lead there and how far it is, and says "unreachable" once
//! failure feedback has blocked every way in. Dijkstra runs over the passages themselves:
//! the robot walks from the start room's centre to a door, from door to door through the
//! rooms in between, and from the last door to the goal room's centre, each leg costing
//! its straight-line (3-D Euclidean) length in metres.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::GraphError;
use crate::graph::{EdgeState, SceneGraph, Vec3};

/// A route between two rooms.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Ids of the rooms passed through, start and goal included.
    pub rooms: Vec<String>,
    /// The passages crossed, in order, as indices into [`SceneGraph::edges`].
    pub doors: Vec<usize>,
    /// Start room centre, each door's position, goal room centre (m).
    pub waypoints: Vec<Vec3>,
    /// Length of the polyline through `waypoints`, metres.
    pub length: f64,
}

/// A search state: having crossed edge `edge` into room `room` (room-list index).
#[derive(Clone, Copy, PartialEq, Eq)]
struct Crossing {
    edge: usize,
    room: usize,
}

/// A heap entry, ordered so that `BinaryHeap` pops the smallest cost first.
struct Queued {
    cost: f64,
    state: usize,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        other.cost.total_cmp(&self.cost)
    }
}

impl SceneGraph {
    /// The shortest route from room `from` to room `to` through open passages at least
    /// `robot_width` metres wide (`None`: any width).
    ///
    /// `Ok(None)` when no such route exists; an error when either id is not a room.
    pub fn route(
        &self,
        from: &str,
        to: &str,
        robot_width: Option<f64>,
    ) -> Result<Option<Route>, GraphError> {
        let start = self.room_index(from)?;
        let goal = self.room_index(to)?;
        let centre = |r: usize| self.room_at(r).position;
        if start == goal {
            return Ok(Some(Route {
                rooms: vec![from.to_owned()],
                doors: Vec::new(),
                waypoints: vec![centre(start)],
                length: 0.0,
            }));
        }

        // Usable edges with their room indices (edges always join known rooms).
        let mut ends = Vec::new();
        for (i, e) in self.edges().iter().enumerate() {
            let wide = robot_width.is_none_or(|w| e.width >= w);
            if e.state == EdgeState::Open && wide {
                ends.push((i, self.room_index(&e.from)?, self.room_index(&e.to)?));
            }
        }
        // States: crossing usable edge k towards its `to` end (2k) or `from` end (2k+1);
        // the last state is "at the goal room's centre".
        let crossing = |s: usize| {
            let (edge, a, b) = ends[s / 2];
            Crossing {
                edge,
                room: if s.is_multiple_of(2) { b } else { a },
            }
        };
        let door = |s: usize| self.edges()[crossing(s).edge].position;
        let goal_state = 2 * ends.len();
        let mut cost = vec![f64::INFINITY; goal_state + 1];
        let mut prev = vec![usize::MAX; goal_state + 1];
        let mut heap = BinaryHeap::new();
        let leaving = |room: usize| {
            ends.iter().enumerate().filter_map(move |(k, &(_, a, b))| {
                if a == room {
                    Some(2 * k)
                } else if b == room {
                    Some(2 * k + 1)
                } else {
                    None
                }
            })
        };
        for s in leaving(start) {
            cost[s] = dist(centre(start), door(s));
            heap.push(Queued {
                cost: cost[s],
                state: s,
            });
        }
        while let Some(Queued { cost: c, state }) = heap.pop() {
            if c > cost[state] {
                continue;
            }
            if state == goal_state {
                break;
            }
            let here = crossing(state);
            let mut relax = |next: usize, step: f64| {
                if c + step < cost[next] {
                    cost[next] = c + step;
                    prev[next] = state;
                    heap.push(Queued {
                        cost: cost[next],
                        state: next,
                    });
                }
            };
            if here.room == goal {
                relax(goal_state, dist(door(state), centre(goal)));
                continue;
            }
            for next in leaving(here.room).filter(|&n| n / 2 != state / 2) {
                relax(next, dist(door(state), door(next)));
            }
        }
        if !cost[goal_state].is_finite() {
            return Ok(None);
        }

        let mut states = Vec::new();
        let mut s = prev[goal_state];
        while s != usize::MAX {
            states.push(s);
            s = prev[s];
        }
        states.reverse();
        let mut rooms = vec![from.to_owned()];
        rooms.extend(
            states
                .iter()
                .map(|&s| self.room_at(crossing(s).room).id.clone()),
        );
        let mut waypoints = vec![centre(start)];
        waypoints.extend(states.iter().map(|&s| door(s)));
        waypoints.push(centre(goal));
        Ok(Some(Route {
            rooms,
            doors: states.iter().map(|&s| crossing(s).edge).collect(),
            waypoints,
            length: cost[goal_state],
        }))
    }
}

fn dist(a: Vec3, b: Vec3) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt()
}

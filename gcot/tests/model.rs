//! The graph model built in code: its rules, queries, mutations and routes.

use serp_gcot::{Edge, EdgeState, GraphError, Node, NodeKind, SceneGraph};

/// A line of rooms a – b – c on one floor, plus a narrow shortcut a – c, each 4 m apart
/// along x; a holds a cup.
fn corridor() -> SceneGraph {
    let mut g = SceneGraph::new("test", Node::new("root", "building", [0.0; 3])).unwrap();
    g.add_floor(Node::new("f0", "floor", [0.0; 3])).unwrap();
    for (i, id) in ["a", "b", "c"].into_iter().enumerate() {
        g.add_room("f0", Node::new(id, "room", [4.0 * i as f64, 0.0, 0.0]))
            .unwrap();
    }
    g.add_object("a", Node::new("cup", "cup", [0.5, 0.0, 0.8]))
        .unwrap();
    g.add_edge(Edge::new("a", "b", [2.0, 0.0, 0.0], 1.0))
        .unwrap();
    g.add_edge(Edge::new("b", "c", [6.0, 0.0, 0.0], 1.0))
        .unwrap();
    // A detour: longer than a–b–c, but only 0.5 m wide.
    g.add_edge(Edge::new("a", "c", [4.0, 3.0, 0.0], 0.5))
        .unwrap();
    g
}

#[test]
fn queries_follow_the_hierarchy() {
    let g = corridor();
    assert_eq!(g.kind("root"), Some(NodeKind::Root));
    assert_eq!(g.kind("f0"), Some(NodeKind::Floor));
    assert_eq!(g.kind("b"), Some(NodeKind::Room));
    assert_eq!(g.kind("cup"), Some(NodeKind::Object));
    assert_eq!(g.kind("nope"), None);
    assert_eq!(g.node("cup").unwrap().tag, "cup");
    assert_eq!(g.object_room("cup").unwrap().id, "a");
    assert_eq!(g.object_floor("cup").unwrap().id, "f0");
    assert_eq!(g.room_floor("c").unwrap().id, "f0");
    let rooms: Vec<_> = g.floor_rooms("f0").unwrap().iter().map(|r| &r.id).collect();
    assert_eq!(rooms, ["a", "b", "c"]);
    let mut n: Vec<_> = g
        .neighbours("a")
        .unwrap()
        .iter()
        .map(|(r, e)| (r.id.clone(), e.width))
        .collect();
    n.sort_by(|x, y| x.0.cmp(&y.0));
    assert_eq!(n, [("b".to_owned(), 1.0), ("c".to_owned(), 0.5)]);
    assert!(g.edge("c", "b").is_some());
    assert!(g.edge("a", "a").is_none());
}

#[test]
fn queries_reject_unknown_ids_and_wrong_levels() {
    let g = corridor();
    assert_eq!(
        g.room_objects("zz").unwrap_err(),
        GraphError::UnknownNode("zz".into())
    );
    assert_eq!(
        g.room_objects("cup").unwrap_err(),
        GraphError::WrongKind {
            id: "cup".into(),
            expected: "room"
        }
    );
    assert!(matches!(
        g.object_room("a"),
        Err(GraphError::WrongKind { .. })
    ));
    assert!(matches!(
        g.floor_rooms("a"),
        Err(GraphError::WrongKind { .. })
    ));
    assert!(matches!(
        g.route("a", "cup", None),
        Err(GraphError::WrongKind { .. })
    ));
}

#[test]
fn building_enforces_the_rules() {
    let mut g = corridor();
    let err = |g: &mut SceneGraph, n: Node| g.add_object("b", n).unwrap_err();
    assert_eq!(
        err(&mut g, Node::new("cup", "cup", [0.0; 3])),
        GraphError::DuplicateId("cup".into())
    );
    assert_eq!(
        err(&mut g, Node::new("a", "cup", [0.0; 3])),
        GraphError::DuplicateId("a".into())
    );
    assert_eq!(
        err(&mut g, Node::new("", "cup", [0.0; 3])),
        GraphError::EmptyId
    );
    assert_eq!(
        err(&mut g, Node::new("x", " ", [0.0; 3])),
        GraphError::EmptyTag { id: "x".into() }
    );
    assert_eq!(
        err(&mut g, Node::new("x", "cup", [f64::NAN, 0.0, 0.0])),
        GraphError::NonFinite {
            id: "x".into(),
            field: "position"
        }
    );
    let mut n = Node::new("x", "cup", [0.0; 3]);
    n.size = [0.1, -0.1, 0.1];
    assert_eq!(
        err(&mut g, n.clone()),
        GraphError::NegativeSize { id: "x".into() }
    );
    n.size = [0.1, f64::INFINITY, 0.1];
    assert!(matches!(
        err(&mut g, n.clone()),
        GraphError::NonFinite { field: "size", .. }
    ));
    n.size = [0.1; 3];
    n.embedding = Some(vec![]);
    assert_eq!(
        err(&mut g, n.clone()),
        GraphError::EmptyEmbedding { id: "x".into() }
    );
    n.embedding = Some(vec![0.0, f32::NAN]);
    assert!(matches!(
        err(&mut g, n.clone()),
        GraphError::NonFinite {
            field: "embedding",
            ..
        }
    ));
    n.embedding = Some(vec![0.0, 1.0]);
    g.add_object("b", n.clone()).unwrap();
    assert_eq!(g.embedding_dim(), Some(2));
    n.id = "y".into();
    n.embedding = Some(vec![0.0, 1.0, 2.0]);
    assert_eq!(
        err(&mut g, n),
        GraphError::EmbeddingDim {
            id: "y".into(),
            expected: 2,
            found: 3
        }
    );
    // The failed adds left no trace.
    assert_eq!(g.objects().count(), 2);
    assert!(g.node("y").is_none());
    assert!(matches!(
        g.add_room("b", Node::new("d", "room", [0.0; 3])),
        Err(GraphError::WrongKind { .. })
    ));
}

#[test]
fn edges_enforce_the_rules() {
    let mut g = corridor();
    let add = |g: &mut SceneGraph, from: &str, to: &str, width: f64| {
        g.add_edge(Edge::new(from, to, [0.0; 3], width))
    };
    assert_eq!(
        add(&mut g, "a", "zz", 1.0),
        Err(GraphError::UnknownNode("zz".into()))
    );
    assert!(matches!(
        add(&mut g, "a", "cup", 1.0),
        Err(GraphError::WrongKind { .. })
    ));
    assert_eq!(
        add(&mut g, "b", "b", 1.0),
        Err(GraphError::SelfEdge("b".into()))
    );
    assert_eq!(
        add(&mut g, "b", "a", 1.0),
        Err(GraphError::DuplicateEdge(["b".into(), "a".into()]))
    );
    g.add_room("f0", Node::new("d", "room", [0.0; 3])).unwrap();
    assert_eq!(
        add(&mut g, "a", "d", -0.8),
        Err(GraphError::NonPositiveWidth {
            rooms: ["a".into(), "d".into()]
        })
    );
    assert_eq!(
        add(&mut g, "a", "d", 0.0),
        Err(GraphError::NonPositiveWidth {
            rooms: ["a".into(), "d".into()]
        })
    );
    assert!(matches!(
        add(&mut g, "a", "d", f64::NAN),
        Err(GraphError::NonFinite { field: "width", .. })
    ));
    assert!(matches!(
        g.add_edge(Edge::new("a", "d", [0.0, f64::INFINITY, 0.0], 1.0)),
        Err(GraphError::NonFinite {
            field: "position",
            ..
        })
    ));
    assert_eq!(g.edges().len(), 3);
}

#[test]
fn route_takes_the_shortest_usable_passages() {
    let mut g = corridor();
    // a → c: through b is 2 + 2 + 2 + 2 = 8 m; the shortcut is 2·√(4² + 3²) = 10 m.
    let r = g.route("a", "c", None).unwrap().unwrap();
    assert_eq!(r.rooms, ["a", "b", "c"]);
    assert_eq!(r.doors, [0, 1]);
    assert_eq!(r.waypoints.len(), 4);
    assert!((r.length - 8.0).abs() < 1e-9);

    g.set_edge_state("c", "b", EdgeState::Blocked).unwrap();
    let r = g.route("a", "c", None).unwrap().unwrap();
    assert_eq!(r.rooms, ["a", "c"]);
    assert_eq!(r.doors, [2]);
    assert!((r.length - 10.0).abs() < 1e-9);
    // The shortcut is too narrow for a 0.6 m robot: c is cut off.
    assert_eq!(g.route("a", "c", Some(0.6)).unwrap(), None);
    assert!(g.route("a", "c", Some(0.5)).unwrap().is_some());

    g.set_edge_state("b", "c", EdgeState::Open).unwrap();
    assert_eq!(
        g.route("a", "c", Some(0.6)).unwrap().unwrap().rooms,
        ["a", "b", "c"]
    );
    let here = g.route("b", "b", None).unwrap().unwrap();
    assert_eq!((here.rooms.len(), here.length), (1, 0.0));
}

#[test]
fn edge_state_needs_an_existing_edge() {
    let mut g = corridor();
    g.add_room("f0", Node::new("d", "room", [0.0; 3])).unwrap();
    assert_eq!(
        g.set_edge_state("a", "d", EdgeState::Blocked),
        Err(GraphError::NoEdge(["a".into(), "d".into()]))
    );
    assert_eq!(
        g.set_edge_state("a", "zz", EdgeState::Blocked),
        Err(GraphError::UnknownNode("zz".into()))
    );
    assert_eq!(g.route("a", "d", None).unwrap(), None);
}

#[test]
fn objects_can_be_removed_and_moved() {
    let mut g = corridor();
    for (id, room) in [("plate", "b"), ("fork", "b")] {
        g.add_object(room, Node::new(id, id, [4.0, 0.0, 0.8]))
            .unwrap();
    }
    let cup = g.remove_object("cup").unwrap();
    assert_eq!(cup.id, "cup");
    assert!(g.node("cup").is_none());
    assert!(g.room_objects("a").unwrap().is_empty());
    // The index still finds the objects stored after the removed one.
    assert_eq!(g.node("fork").unwrap().id, "fork");
    assert_eq!(g.object_room("fork").unwrap().id, "b");
    assert_eq!(
        g.remove_object("cup"),
        Err(GraphError::UnknownNode("cup".into()))
    );
    assert!(matches!(
        g.remove_object("a"),
        Err(GraphError::WrongKind { .. })
    ));

    g.move_object("plate", "c", [8.5, 0.2, 0.9]).unwrap();
    assert_eq!(g.object_room("plate").unwrap().id, "c");
    assert_eq!(g.node("plate").unwrap().position, [8.5, 0.2, 0.9]);
    let in_b: Vec<_> = g.room_objects("b").unwrap().iter().map(|o| &o.id).collect();
    assert_eq!(in_b, ["fork"]);
    assert_eq!(
        g.move_object("plate", "zz", [0.0; 3]),
        Err(GraphError::UnknownNode("zz".into()))
    );
    assert!(matches!(
        g.move_object("plate", "a", [f64::NAN; 3]),
        Err(GraphError::NonFinite { .. })
    ));
    assert_eq!(g.object_room("plate").unwrap().id, "c");
    assert_eq!(
        g.move_object("ghost", "a", [0.0; 3]),
        Err(GraphError::UnknownNode("ghost".into()))
    );
}

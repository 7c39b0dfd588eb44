//! The prompt text of scene graph views: which nodes and passages a view shows, and how.

mod common;

use std::collections::BTreeSet;

use common::fixture;
use serp_gcot::{Edge, EdgeState, GraphError, GraphView, Node, SceneGraph, load_json};

fn home() -> SceneGraph {
    load_json(&fixture("home.json")).unwrap()
}

fn office() -> SceneGraph {
    load_json(&fixture("office.json")).unwrap()
}

fn ids<'a>(nodes: impl IntoIterator<Item = &'a Node>) -> BTreeSet<&'a str> {
    nodes.into_iter().map(|n| n.id.as_str()).collect()
}

/// Whether `text` has a line for node `id` (written `id[tag]`).
fn shows(text: &str, id: &str) -> bool {
    text.lines().any(|l| {
        l.trim_start()
            .trim_start_matches("room ")
            .trim_start_matches("floor ")
            .starts_with(&format!("{id}["))
    })
}

#[test]
fn rendering_is_deterministic() {
    let (a, b) = (home(), home());
    assert_eq!(
        GraphView::full(&a).render(&a),
        GraphView::full(&b).render(&b)
    );
    let one = GraphView::subset(&a, ["bed_1", "kitchen_sink", "tv"]).unwrap();
    let other = GraphView::subset(&a, ["tv", "kitchen_sink", "bed_1", "tv"]).unwrap();
    assert_eq!(one, other);
    assert_eq!(one.render(&a), other.render(&b));
}

#[test]
fn full_view_shows_every_node_and_passage() {
    let g = home();
    let text = GraphView::full(&g).render(&g);
    for node in g.floors().chain(g.rooms()).chain(g.objects()) {
        assert!(shows(&text, &node.id), "{} missing from\n{text}", node.id);
    }
    assert!(text.starts_with("scene home: house[building]"));
    let passages = text
        .lines()
        .skip_while(|l| !l.starts_with("passages"))
        .skip(1);
    assert_eq!(passages.count(), g.edges().len());
    assert_eq!(GraphView::full(&g).edges(&g).len(), g.edges().len());
    // Every node on one line (plus the root and the passages heading).
    let nodes = 1 + g.floors().count() + g.rooms().count() + g.objects().count();
    assert_eq!(text.lines().count(), nodes + 1 + g.edges().len());
}

#[test]
fn subset_is_its_nodes_plus_their_ancestors() {
    let g = home();
    let view = GraphView::subset(&g, ["bathroom_sink", "bed_1"]).unwrap();
    let expected = BTreeSet::from([
        "house",
        "ground_floor",
        "bathroom",
        "bathroom_sink",
        "bedroom_1",
        "bed_1",
    ]);
    assert_eq!(ids(view.nodes(&g)), expected);
    assert_eq!(view.ids().collect::<BTreeSet<_>>(), expected);
    let text = view.render(&g);
    for node in g.floors().chain(g.rooms()).chain(g.objects()) {
        assert_eq!(
            shows(&text, &node.id),
            expected.contains(node.id.as_str()),
            "{}",
            node.id
        );
    }
    // Only passages between two shown rooms.
    for e in view.edges(&g) {
        assert!(expected.contains(e.from.as_str()) && expected.contains(e.to.as_str()));
    }
    let both = |e: &&Edge| expected.contains(e.from.as_str()) && expected.contains(e.to.as_str());
    assert_eq!(view.edges(&g).len(), g.edges().iter().filter(both).count());
    // No object counts in a distilled graph.
    assert!(!text.contains("objects"), "{text}");
}

#[test]
fn subset_of_a_room_or_floor_brings_no_objects() {
    let g = office();
    let floor = g.floors().nth(1).unwrap().id.clone();
    let room = g.rooms().next().unwrap().id.clone();
    let view = GraphView::subset(&g, [&room, &floor]).unwrap();
    let shown = ids(view.nodes(&g));
    let first_floor = g.room_floor(&room).unwrap().id.as_str();
    assert_eq!(
        shown,
        BTreeSet::from([
            g.root().id.as_str(),
            first_floor,
            floor.as_str(),
            room.as_str()
        ])
    );
}

#[test]
fn unknown_ids_are_refused() {
    let g = home();
    let err = GraphView::subset(&g, ["bed_1", "unicorn"]).unwrap_err();
    assert!(
        matches!(err, GraphError::UnknownNode(ref id) if id == "unicorn"),
        "{err}"
    );
    let mut view = GraphView::collapsed(&g);
    assert!(matches!(
        view.expand(&g, "bed_1"),
        Err(GraphError::WrongKind { .. })
    ));
    assert!(matches!(
        view.contract(&g, "nowhere"),
        Err(GraphError::UnknownNode(_))
    ));
}

#[test]
fn collapsed_view_counts_objects_and_lists_none() {
    let g = home();
    let view = GraphView::collapsed(&g);
    let text = view.render(&g);
    assert!(view.object_counts());
    for object in g.objects() {
        assert!(!shows(&text, &object.id), "{} listed in\n{text}", object.id);
    }
    for room in g.rooms() {
        assert!(shows(&text, &room.id));
        let n = g.room_objects(&room.id).unwrap().len();
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("room {}[", room.id)))
            .unwrap();
        if n > 0 {
            let plural = if n == 1 { "" } else { "s" };
            assert!(line.ends_with(&format!(" {n} object{plural}")), "{line}");
        }
    }
    assert_eq!(view.edges(&g).len(), g.edges().len());
}

#[test]
fn expand_and_contract_are_subsets() {
    let g = home();
    let collapsed = GraphView::collapsed(&g);
    let mut view = collapsed.clone();
    view.expand(&g, "kitchen").unwrap();
    let text = view.render(&g);
    for object in g.room_objects("kitchen").unwrap() {
        assert!(shows(&text, &object.id));
    }
    assert!(!shows(&text, "sofa"));
    let kitchen = text
        .lines()
        .find(|l| l.starts_with("room kitchen["))
        .unwrap();
    assert!(!kitchen.contains("objects"), "{kitchen}");
    // An expanded view is the collapsed one plus the room's objects.
    let mut by_ids: Vec<String> = collapsed.ids().map(str::to_owned).collect();
    by_ids.extend(
        g.room_objects("kitchen")
            .unwrap()
            .iter()
            .map(|o| o.id.clone()),
    );
    assert_eq!(
        GraphView::subset(&g, &by_ids)
            .unwrap()
            .with_object_counts(true),
        view
    );
    view.contract(&g, "kitchen").unwrap();
    assert_eq!(view, collapsed);
    assert_eq!(view.render(&g), collapsed.render(&g));
}

#[test]
fn partly_shown_rooms_count_the_rest() {
    let g = home();
    let view = GraphView::subset(&g, ["kettle"])
        .unwrap()
        .with_object_counts(true);
    let text = view.render(&g);
    let n = g.room_objects("kitchen").unwrap().len() - 1;
    let kitchen = text
        .lines()
        .find(|l| l.starts_with("room kitchen["))
        .unwrap();
    assert!(
        kitchen.ends_with(&format!(" {n} more objects")),
        "{kitchen}"
    );
}

#[test]
fn blocked_passages_are_rendered_blocked() {
    let g = office();
    let text = GraphView::full(&g).render(&g);
    let blocked: Vec<&Edge> = g
        .edges()
        .iter()
        .filter(|e| e.state == EdgeState::Blocked)
        .collect();
    assert!(!blocked.is_empty(), "office.json has a blocked passage");
    for e in &blocked {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!(" {}~{} ", e.from, e.to)))
            .unwrap();
        assert!(line.ends_with(" blocked"), "{line}");
    }

    let mut g = home();
    let line_of = |g: &SceneGraph| {
        GraphView::full(g)
            .render(g)
            .lines()
            .find(|l| l.starts_with(" kitchen~corridor "))
            .unwrap()
            .to_owned()
    };
    assert_eq!(line_of(&g), " kitchen~corridor (4,2,1) 0.9 open");
    g.set_edge_state("corridor", "kitchen", EdgeState::Blocked)
        .unwrap();
    assert_eq!(line_of(&g), " kitchen~corridor (4,2,1) 0.9 blocked");
}

/// A two-room graph whose numbers and texts test the formatting.
fn odd() -> SceneGraph {
    let mut g = SceneGraph::new("odd\nscene", Node::new("r", "site", [0.0; 3])).unwrap();
    g.add_floor(Node::new("f", "floor", [0.0; 3])).unwrap();
    g.add_room("f", Node::new("a", "hall", [-0.04, 12.25, 1.3]))
        .unwrap();
    g.add_room("f", Node::new("b", "store", [-1.96, 0.05, 1.3]))
        .unwrap();
    let mut cup = Node::new("cup", "tea  cup", [0.349, -0.351, 0.75]);
    cup.description = "white, \"chipped\"\nhandle".into();
    cup.affordances = vec!["drink from".into(), "fill".into()];
    g.add_object("a", cup).unwrap();
    g.add_edge(Edge::new("a", "b", [-1.0, 0.0, 1.0], 0.756))
        .unwrap();
    g
}

#[test]
fn numbers_are_rounded_and_texts_kept_on_one_line() {
    let g = odd();
    let expected = [
        "scene odd scene: r[site]",
        "floor f[floor]",
        "room a[hall] (0,12.3,1.3)",
        " cup[tea cup] (0.3,-0.4,0.8) affords drink from,fill \"white, 'chipped' handle\"",
        "room b[store] (-2,0.1,1.3)",
        "passages",
        " a~b (-1,0,1) 0.76 open",
        "",
    ];
    assert_eq!(GraphView::full(&g).render(&g), expected.join("\n"));
}

#[test]
fn views_follow_changes_of_the_graph() {
    let mut g = home();
    let view = GraphView::subset(&g, ["kettle", "tv"]).unwrap();
    g.move_object("kettle", "study", [1.0, 1.0, 1.0]).unwrap();
    let shown = ids(view.nodes(&g));
    assert!(
        shown.contains("study") && shown.contains("kettle"),
        "{shown:?}"
    );
    g.remove_object("tv").unwrap();
    let text = view.render(&g);
    assert!(!shows(&text, "tv"));
    assert!(shows(&text, "kettle") && shows(&text, "study"));
}

#[test]
fn the_format_sentence_names_units_and_states() {
    for word in [
        "id[tag]", "(x,y,z)", "metres", "passages", "blocked", "width",
    ] {
        assert!(serp_gcot::GRAPH_FORMAT.contains(word), "{word}");
    }
}

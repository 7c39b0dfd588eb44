//! Element_Feature on the home fixture: every text names its room, floor and surroundings.

mod common;

use serp_gcot::{EdgeState, GraphError, feature_text, load_json};

fn home() -> serp_gcot::SceneGraph {
    load_json(&common::fixture("home.json")).unwrap()
}

#[test]
fn object_texts_name_category_room_floor_neighbours_and_affordances() {
    let g = home();
    assert_eq!(
        feature_text(&g, "kitchen_sink").unwrap(),
        "kitchen_sink (sink) in kitchen on ground_floor; near kettle, stove, microwave; \
         affords wash, fill; steel sink under the window"
    );
    assert_eq!(
        feature_text(&g, "basketball").unwrap(),
        "basketball in bedroom_2 (bedroom) on ground_floor; on toy box; near bed, wardrobe; \
         affords pick, play; orange basketball on the toy box"
    );
    let nightstand = feature_text(&g, "nightstand_1").unwrap();
    assert!(
        nightstand.contains("under lamp, alarm clock"),
        "{nightstand}"
    );
    for object in g.objects() {
        let text = feature_text(&g, &object.id).unwrap();
        let room = g.object_room(&object.id).unwrap();
        assert!(text.starts_with(&object.id), "{text}");
        // The tag is left out only when the id spells it ("shoe_rack" for "shoe rack").
        assert!(
            text.contains(&object.tag) || object.id.replace('_', " ") == object.tag,
            "{text}"
        );
        assert!(text.contains(&format!(" in {}", room.id)), "{text}");
        assert!(text.contains("on ground_floor"), "{text}");
        if g.room_objects(&room.id).unwrap().len() > 1 {
            assert!(text.contains("; near ") || text.contains("; on "), "{text}");
        }
    }
}

#[test]
fn room_texts_name_contents_and_doors_and_follow_feedback() {
    let mut g = home();
    assert_eq!(
        feature_text(&g, "bedroom_2").unwrap(),
        "bedroom_2 (bedroom) on ground_floor; contains bed, wardrobe, toy box, basketball; \
         doors to corridor, study"
    );
    g.set_edge_state("study", "bedroom_2", EdgeState::Blocked)
        .unwrap();
    g.move_object("basketball", "study", [11.0, 9.0, 0.12])
        .unwrap();
    assert_eq!(
        feature_text(&g, "bedroom_2").unwrap(),
        "bedroom_2 (bedroom) on ground_floor; contains bed, wardrobe, toy box; \
         doors to corridor, study (blocked)"
    );
    let study = feature_text(&g, "study").unwrap();
    assert!(study.contains("basketball"), "{study}");
    assert!(study.contains("doors to bedroom_2 (blocked)"), "{study}");
    assert_eq!(
        feature_text(&g, "ground_floor").unwrap(),
        "ground_floor (floor) in house; rooms kitchen, living_room, corridor, bathroom, \
         bedroom_1, bedroom_2, study"
    );
}

#[test]
fn texts_are_deterministic_and_unknown_ids_fail() {
    let (a, b) = (home(), home());
    for node in a.rooms().chain(a.objects()) {
        assert_eq!(feature_text(&a, &node.id), feature_text(&b, &node.id));
    }
    assert_eq!(
        feature_text(&a, "garage"),
        Err(GraphError::UnknownNode("garage".into()))
    );
}

//! What a sub-task names in the scene graph: object categories, rooms and floors, said
//! in the user's words and matched against the graph's labels in theirs.
//!
//! A label is matched by any of its names ([`crate::vocabulary::names_of`]: its own
//! words, `snake_case` split, and the other household names of the same thing), the last
//! word possibly plural. What the sub-task says beyond those names — its content words
//! — is kept too: "go to the kitchen" names only a place, "wash my hands in the
//! bathroom" asks for something in it, which [`crate::meaning`] then finds by meaning.

use crate::graph::{Node, SceneGraph};
use crate::vocabulary::{names_of, singular};

/// What sub-task text names in the scene graph.
///
/// Every list names only what exists in the graph, in the graph's order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SearchIntent {
    /// Object categories (tags) the sub-task names, e.g. `["sink"]`.
    pub tags: Vec<String>,
    /// Ids of the rooms the sub-task names, by id or by tag ("the bedroom" names every
    /// room tagged `bedroom`, unless one of them is named by its id, "bedroom_2").
    pub rooms: Vec<String>,
    /// Ids of the floors the sub-task confines itself to ("on the top floor",
    /// "downstairs", "the first floor"); empty for anywhere.
    pub floors: Vec<String>,
    /// The sub-task's words that name nothing of the graph and are not function words,
    /// requests or motions ("wash", "hands" in "wash my hands in the bathroom"); empty
    /// when it only names places ("could you go to the kitchen?").
    pub content: Vec<String>,
}

impl SearchIntent {
    /// Whether the sub-task names nothing of the graph and says nothing else either.
    pub fn is_empty(&self) -> bool {
        self.tags.is_empty() && self.rooms.is_empty() && self.content.is_empty()
    }

    /// Whether it asks to go to a named room and for nothing in it.
    pub fn is_room_goal(&self) -> bool {
        self.tags.is_empty() && !self.rooms.is_empty() && self.content.is_empty()
    }
}

/// Words that carry no goal of their own: articles, pronouns, prepositions, requests,
/// and the verbs of going and looking. Generic English, not the words of any task.
const FUNCTION_WORDS: &[&str] = &[
    "a",
    "about",
    "all",
    "also",
    "am",
    "an",
    "and",
    "any",
    "are",
    "around",
    "as",
    "at",
    "be",
    "been",
    "by",
    "can",
    "come",
    "could",
    "do",
    "does",
    "down",
    "find",
    "for",
    "from",
    "get",
    "go",
    "going",
    "head",
    "here",
    "i",
    "im",
    "in",
    "into",
    "is",
    "it",
    "its",
    "just",
    "kindly",
    "let",
    "like",
    "locate",
    "look",
    "m",
    "may",
    "me",
    "might",
    "move",
    "my",
    "near",
    "need",
    "next",
    "now",
    "of",
    "off",
    "on",
    "one",
    "onto",
    "or",
    "our",
    "out",
    "over",
    "please",
    "s",
    "search",
    "should",
    "show",
    "so",
    "some",
    "somewhere",
    "that",
    "the",
    "then",
    "there",
    "this",
    "to",
    "toward",
    "towards",
    "up",
    "us",
    "visit",
    "walk",
    "want",
    "we",
    "where",
    "which",
    "will",
    "with",
    "would",
    "you",
    "your",
];

/// What sub-task `subtask` names in `graph` ([`SearchIntent`]).
///
/// Categories and rooms (by tag or id) match when one of their names appears word for
/// word, the last word possibly plural. A category word not part of a longer category
/// also names the categories it ends ("a table" names coffee and dining tables; "the
/// coffee table" only that one). Floors match by id or tag, or as "top floor"/
/// "upstairs" (the highest), "ground floor"/"downstairs" (the lowest) and "middle floor";
/// rooms named then keep to them.
pub fn search_intent(subtask: &str, graph: &SceneGraph) -> SearchIntent {
    let words = words_of(subtask);
    let mut used = vec![false; words.len()];
    let tags = named_tags(&words, graph, &mut used);
    let floors = named_floors(&words, graph, &mut used);
    let rooms = named_rooms(&words, graph, &floors, &mut used);
    let content = words
        .iter()
        .zip(&used)
        .filter(|(w, used)| !**used && !FUNCTION_WORDS.contains(&w.as_str()))
        .map(|(w, _)| w.clone())
        .collect();
    SearchIntent {
        tags,
        rooms,
        floors,
        content,
    }
}

/// The lower-case words of `text`.
pub(crate) fn words_of(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

/// The distinct object tags of `graph`, in graph order.
pub(crate) fn object_tags(graph: &SceneGraph) -> Vec<&str> {
    let mut tags: Vec<&str> = Vec::new();
    for object in graph.objects() {
        if !tags.contains(&object.tag.as_str()) {
            tags.push(&object.tag);
        }
    }
    tags
}

/// The object categories of `graph` that `words` name, in graph order: a name said
/// whole, or the head word of the label's own words said where no longer named category
/// covers it (not of a synonym: "freezer" is no "fridge freezer"); marks the words used.
fn named_tags(words: &[String], graph: &SceneGraph, used: &mut [bool]) -> Vec<String> {
    let categories: Vec<(&str, Vec<String>)> = object_tags(graph)
        .into_iter()
        .map(|tag| (tag, names_of(tag)))
        .collect();
    // Word positions inside a named category of two or more words.
    let mut qualified = vec![false; words.len()];
    for name in categories
        .iter()
        .flat_map(|(_, n)| n)
        .filter(|n| n.contains(' '))
    {
        mark(words, name, &mut qualified);
    }
    let head_said = |name: &str| {
        let head = name.split_whitespace().last().unwrap_or(name);
        words
            .iter()
            .zip(&qualified)
            .position(|(w, &q)| !q && same_word(w, head))
    };
    let said_whole = |name: &str| {
        // An occurrence not inside a longer named category ("bowl" in "key bowl").
        let len = name.split_whitespace().count();
        occurrences(words, name)
            .into_iter()
            .any(|at| len > 1 || !qualified[at])
    };
    let mut tags = Vec::new();
    for (tag, names) in &categories {
        let mut named = false;
        for (k, name) in names.iter().enumerate() {
            if said_whole(name) {
                mark(words, name, used);
                named = true;
            } else if let Some(at) = head_said(name).filter(|_| k == 0) {
                used[at] = true;
                named = true;
            }
        }
        if named {
            tags.push((*tag).to_owned());
        }
    }
    tags
}

/// The rooms `words` name by id or by a name of their tag, on `floors` when those are
/// named; marks the words used.
fn named_rooms(
    words: &[String],
    graph: &SceneGraph,
    floors: &[String],
    used: &mut [bool],
) -> Vec<String> {
    let by_id: Vec<&Node> = graph
        .rooms()
        .filter(|r| mark(words, &id_words(&r.id), used))
        .collect();
    let on_floor = |room: &Node| {
        floors.is_empty()
            || graph
                .room_floor(&room.id)
                .is_ok_and(|f| floors.contains(&f.id))
    };
    let mut rooms = Vec::new();
    for room in graph.rooms() {
        let mut by_tag = false;
        for name in names_of(&room.tag) {
            by_tag |= mark(words, &name, used);
        }
        // "bedroom_1" names that room, not every bedroom.
        let by_tag = by_tag && !by_id.iter().any(|r| r.tag == room.tag);
        if (by_id.contains(&room) || by_tag) && on_floor(room) {
            rooms.push(room.id.clone());
        }
    }
    rooms
}

/// The floors of `graph` that `words` name (see [`search_intent`]); marks the words used.
fn named_floors(words: &[String], graph: &SceneGraph, used: &mut [bool]) -> Vec<String> {
    let mut floors: Vec<&Node> = graph.floors().collect();
    floors.sort_by(|a, b| a.position[2].total_cmp(&b.position[2]));
    let pick = |i: usize| floors.get(i).map(|f| f.id.clone());
    let said = |phrases: &[&str], used: &mut [bool]| {
        let mut any = false;
        for phrase in phrases {
            any |= mark(words, phrase, used);
        }
        any
    };
    let relative = if floors.len() < 2 {
        None
    } else if said(&["top floor", "upstairs", "upper floor"], used) {
        pick(floors.len() - 1)
    } else if said(&["ground floor", "downstairs", "bottom floor"], used) {
        pick(0)
    } else if floors.len() >= 3 && said(&["middle floor"], used) {
        pick(floors.len() / 2)
    } else {
        None
    };
    if let Some(f) = relative {
        return vec![f];
    }
    floors
        .iter()
        .filter(|f| mark(words, &id_words(&f.id), used))
        .map(|f| f.id.clone())
        .collect()
}

/// The words of an id, numbers kept ("bedroom_1" → "bedroom 1": that room, not every
/// bedroom).
fn id_words(id: &str) -> String {
    words_of(id).join(" ")
}

/// Marks the words of every occurrence of `name` in `words`; whether there was one.
fn mark(words: &[String], name: &str, used: &mut [bool]) -> bool {
    let len = name.split_whitespace().count();
    let at = occurrences(words, name);
    for &start in &at {
        used[start..start + len].iter_mut().for_each(|u| *u = true);
    }
    !at.is_empty()
}

/// Where the words of `name` start in `words` (the last one possibly plural).
fn occurrences(words: &[String], name: &str) -> Vec<usize> {
    let name: Vec<&str> = name.split_whitespace().collect();
    if name.is_empty() || name.len() > words.len() {
        return Vec::new();
    }
    let last = name.len() - 1;
    words
        .windows(name.len())
        .enumerate()
        .filter(|(_, w)| {
            w[..last].iter().zip(&name[..last]).all(|(a, b)| a == b)
                && same_word(&w[last], name[last])
        })
        .map(|(i, _)| i)
        .collect()
}

/// Whether `word` is `base` or a plural of it.
fn same_word(word: &str, base: &str) -> bool {
    word == base || singular(word) == base
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Node;

    /// Two floors; a kitchen with a refrigerator and a coffee table's cousin, a bathroom.
    fn house() -> SceneGraph {
        let mut g = SceneGraph::new("h", Node::new("h", "building", [0.0; 3])).unwrap();
        g.add_floor(Node::new("ground_floor", "floor", [0.0; 3]))
            .unwrap();
        g.add_floor(Node::new("first_floor", "floor", [0.0, 0.0, 3.0]))
            .unwrap();
        g.add_room("ground_floor", Node::new("kitchen_1", "kitchen", [0.0; 3]))
            .unwrap();
        g.add_room(
            "first_floor",
            Node::new("bath_1", "bathroom", [0.0, 0.0, 3.0]),
        )
        .unwrap();
        for (id, tag) in [
            ("o1", "refrigerator"),
            ("o2", "dining_table"),
            ("o3", "potted_plant"),
            ("o4", "table"),
        ] {
            g.add_object("kitchen_1", Node::new(id, tag, [0.0; 3]))
                .unwrap();
        }
        g.add_object("bath_1", Node::new("o5", "sink", [0.0, 0.0, 3.0]))
            .unwrap();
        g
    }

    #[test]
    fn labels_are_named_by_their_words_synonyms_and_plurals() {
        let g = house();
        let tags = |s: &str| search_intent(s, &g).tags;
        assert_eq!(tags("open the fridge"), ["refrigerator"]);
        assert_eq!(tags("water the potted plants"), ["potted_plant"]);
        assert_eq!(tags("water the houseplant"), ["potted_plant"]);
        assert_eq!(tags("find a table"), ["dining_table", "table"]);
        assert_eq!(tags("find the dining table"), ["dining_table"]);
        assert!(tags("I am thirsty").is_empty());
    }

    #[test]
    fn rooms_floors_and_what_else_is_said() {
        let g = house();
        let i = search_intent("could you go to the kitchen?", &g);
        assert_eq!(i.rooms, ["kitchen_1"]);
        assert!(i.is_room_goal(), "{i:?}");
        let i = search_intent("wash my hands in the washroom upstairs", &g);
        assert_eq!(i.rooms, ["bath_1"]);
        assert_eq!(i.floors, ["first_floor"]);
        assert_eq!(i.content, ["wash", "hands"]);
        assert!(!i.is_room_goal());
        assert_eq!(
            search_intent("go to the first floor", &g).floors,
            ["first_floor"]
        );
        assert!(search_intent("please, go there", &g).is_empty());
    }
}

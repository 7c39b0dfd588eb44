//! The offline reasoner's sub-task decomposition and search intents.
//!
//! GCOT (Section IV-B of the SERP paper) first splits an instruction into sub-tasks and
//! retrieves graph elements for each. With a language model the split is the model's;
//! without one (offline, or as a fallback) [`decompose`] splits deterministically on the
//! words that mark a sequence, and [`search_intent`] says what each sub-task needs from
//! the graph — object categories, rooms, affordances — using keyword lists and the
//! graph's own vocabulary of tags and affordances.

use crate::graph::{Node, NodeKind, SceneGraph};

/// At most this many sub-tasks come out of [`decompose`]; further pieces are joined onto
/// the last one, so no part of the instruction is lost.
pub const MAX_SUBTASKS: usize = 8;

/// Words that start a reason clause ("wash hands *since* they are dirty"); a bare "and"
/// inside a reason does not split it.
const REASON_WORDS: [&str; 3] = ["since", "because", "cause"];

/// Words dropped from the start of a sub-task: politeness and leftover sequence words.
const LEADING_FILLERS: [&str; 7] = [
    "first", "firstly", "please", "and", "then", "also", "lastly",
];

/// Verbs that begin a new action: after "and" or a comma they start a new sub-task.
const ACTION_VERBS: &[&str] = &[
    "bring", "carry", "charge", "check", "clean", "close", "come", "cook", "deliver", "drop",
    "dry", "eat", "feed", "fetch", "fill", "find", "fold", "get", "give", "go", "grab", "hang",
    "heat", "leave", "lie", "look", "make", "move", "open", "pick", "place", "play", "prepare",
    "put", "read", "relax", "rest", "return", "rinse", "search", "sit", "sleep", "store", "switch",
    "take", "throw", "tidy", "turn", "visit", "walk", "wash", "watch", "wipe", "work",
];

/// Splits `instruction` into its sub-tasks, in order.
///
/// A new sub-task starts at a sentence end (`.`, `!`, `?`) or `;`, at "then" (with a
/// preceding "and" or comma), "after that", "afterwards", "finally", "(and) last(ly)",
/// "when you are done", and at "and" or a
/// comma followed by an action verb ("go to the kitchen and wash the dishes"). Inside a
/// reason clause ("since", "because") an "and" without a comma before it does not split,
/// and a sub-task that
/// opens with its reason ("since it is late, go to bed") is not split at its comma.
/// The marker words are dropped, as are leading fillers ("first", "please"); pieces are
/// trimmed of spaces and trailing punctuation, pieces without a word ([`has_word`]: only
/// dashes or symbols left) dropped, and the count capped at [`MAX_SUBTASKS`]. The words
/// themselves keep their case.
pub fn decompose(instruction: &str) -> Vec<String> {
    let words: Vec<&str> = instruction.split_whitespace().collect();
    let mut pieces: Vec<String> = Vec::new();
    let mut current: Vec<&str> = Vec::new();
    let mut in_reason = false;
    let mut i = 0;
    while i < words.len() {
        let word = words[i];
        let lower = bare(word);
        let next = words.get(i + 1).map(|w| bare(w));
        let after_comma = i > 0 && words[i - 1].ends_with(',');
        let opens_with_reason = current
            .first()
            .is_some_and(|w| REASON_WORDS.contains(&bare(w).as_str()));

        let marker_len = match (lower.as_str(), next.as_deref()) {
            ("after", Some("that" | "which")) => 2,
            ("then" | "afterwards" | "finally" | "afterward", _) => 1,
            ("and", Some("then" | "afterwards" | "finally" | "afterward")) => 2,
            ("and", Some("after")) if words.get(i + 2).is_some_and(|w| bare(w) == "that") => 3,
            ("and", Some("last" | "lastly")) => 2,
            ("lastly", _) => 1,
            ("last", _) if after_comma || i == 0 => 1,
            ("when" | "once", Some("you"))
                if words.get(i + 2).is_some_and(|w| bare(w) == "are")
                    && words.get(i + 3).is_some_and(|w| bare(w) == "done") =>
            {
                4
            }
            ("and", Some(verb)) if (!in_reason || after_comma) && ACTION_VERBS.contains(&verb) => 1,
            _ => 0,
        };
        let comma_verb = after_comma
            && !opens_with_reason
            && ACTION_VERBS.contains(&lower.as_str())
            && !current.is_empty();
        if marker_len > 0 || comma_verb {
            flush(&mut pieces, &mut current);
            in_reason = false;
            i += marker_len;
            continue;
        }
        if REASON_WORDS.contains(&lower.as_str()) {
            in_reason = true;
        }
        current.push(word);
        if ends_sentence(word) {
            flush(&mut pieces, &mut current);
            in_reason = false;
        }
        i += 1;
    }
    flush(&mut pieces, &mut current);

    if pieces.len() > MAX_SUBTASKS {
        let rest = pieces.split_off(MAX_SUBTASKS - 1);
        pieces.push(rest.join(", then "));
    }
    pieces
}

/// Ends the current sub-task: drops leading fillers and trailing punctuation, keeps it if
/// a word is left.
fn flush(pieces: &mut Vec<String>, current: &mut Vec<&str>) {
    let start = current
        .iter()
        .position(|w| !LEADING_FILLERS.contains(&bare(w).as_str()))
        .unwrap_or(current.len());
    let text = current[start..].join(" ");
    let text = text.trim_end_matches(|c: char| c.is_ascii_punctuation() || c.is_whitespace());
    if has_word(text) {
        pieces.push(text.to_owned());
    }
    current.clear();
}

/// Whether `text` has a word: a letter or a digit, of any script. Text without one
/// (empty, spaces, punctuation, dashes, emoji) names nothing to plan for, and the
/// embedders have nothing to embed in it.
pub fn has_word(text: &str) -> bool {
    text.chars().any(char::is_alphanumeric)
}

/// Whether `word` ends a sentence or clause list: a trailing `.`, `!`, `?` or `;`.
fn ends_sentence(word: &str) -> bool {
    word.ends_with(['.', '!', '?', ';'])
}

/// `word` lower-cased, without punctuation at either end.
fn bare(word: &str) -> String {
    word.trim_matches(|c: char| !c.is_alphanumeric())
        .to_lowercase()
}

/// What a sub-task needs from the scene graph, for retrieval and selection.
///
/// Every list names only what exists in the graph, in the graph's order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SearchIntent {
    /// Object categories (tags) the sub-task names, e.g. `["sink"]`.
    pub tags: Vec<String>,
    /// Ids of the rooms the sub-task names, by id or by tag ("the bedroom" names every
    /// room tagged `bedroom`, unless one of them is named by its id, "bedroom_2").
    pub rooms: Vec<String>,
    /// Affordances the sub-task needs, e.g. `["wash"]` for "clean the cup": named
    /// directly, or implied by a keyword.
    pub affordances: Vec<String>,
    /// Ids of the floors the sub-task confines itself to ("on the top floor",
    /// "downstairs", "the first floor"); empty for anywhere.
    pub floors: Vec<String>,
}

impl SearchIntent {
    /// The node kinds to retrieve for this sub-task: objects when it names a category or
    /// affordance, rooms when it names a room, both when it names neither.
    pub fn kinds(&self) -> Vec<NodeKind> {
        let objects = !self.tags.is_empty() || !self.affordances.is_empty();
        let rooms = !self.rooms.is_empty();
        match (rooms, objects) {
            (true, false) => vec![NodeKind::Room],
            (false, true) => vec![NodeKind::Object],
            _ => vec![NodeKind::Room, NodeKind::Object],
        }
    }

    /// Whether the sub-task named nothing the graph has (a floor alone names nothing to
    /// go to).
    pub fn is_empty(&self) -> bool {
        self.tags.is_empty() && self.rooms.is_empty() && self.affordances.is_empty()
    }
}

/// Keywords that imply an affordance: `(keyword, affordance)`. A sub-task word equal to
/// the keyword (or an inflection of it) asks for the affordance. "work out" is read as
/// the one word "workout".
const AFFORDANCE_KEYWORDS: [(&str, &str); 33] = [
    ("asleep", "sleep"),
    ("bath", "bathe"),
    ("boil", "boil"),
    ("clean", "wash"),
    ("coffee", "boil"),
    ("cold", "cool"),
    ("cook", "cook"),
    ("dirty", "wash"),
    ("eat", "eat"),
    ("film", "watch"),
    ("football", "watch"),
    ("freeze", "cool"),
    ("hungry", "eat"),
    ("laundry", "launder"),
    ("lie", "lie"),
    ("match", "watch"),
    ("meal", "eat"),
    ("movie", "watch"),
    ("thirsty", "drink"),
    ("workout", "exercise"),
    ("nap", "sleep"),
    ("relax", "sit"),
    ("rest", "lie"),
    ("rinse", "wash"),
    ("sit", "sit"),
    ("sleep", "sleep"),
    ("sport", "play"),
    ("tea", "boil"),
    ("tired", "sleep"),
    ("toilet", "flush"),
    ("tv", "watch"),
    ("warm", "heat"),
    ("work", "work"),
];

/// What sub-task `subtask` needs from `graph`.
///
/// Tags and room tags or ids (underscores read as spaces) match when their words appear
/// consecutively in the sub-task, the last one possibly plural ("cups", "dishes"). A
/// category word not part of a longer category also names the categories it ends
/// ("a table" names coffee and dining tables; "the coffee table" only that one).
/// Affordances match when the graph has them and the sub-task says them (with "-s",
/// "-es", "-ed", "-ing" endings) or says a keyword that implies them ("tired" → sleep);
/// they are listed in the order the sub-task says them. Floors match by id or tag, or as "top floor"/"upstairs" (the highest), "ground
/// floor"/"downstairs" (the lowest) and "middle floor"; rooms named then keep to them.
pub fn search_intent(subtask: &str, graph: &SceneGraph) -> SearchIntent {
    let words = words_of(subtask);
    let mut intent = SearchIntent {
        tags: named_tags(&words, graph),
        ..SearchIntent::default()
    };
    intent.floors = named_floors(&words, graph);
    let by_id: Vec<&Node> = graph
        .rooms()
        .filter(|r| names(&words, &r.id.replace('_', " ")))
        .collect();
    for room in graph.rooms() {
        // "bedroom_1" names that room, not every bedroom.
        let by_tag = names(&words, &room.tag) && !by_id.iter().any(|r| r.tag == room.tag);
        let on_floor = intent.floors.is_empty()
            || graph
                .room_floor(&room.id)
                .is_ok_and(|f| intent.floors.contains(&f.id));
        if (by_id.contains(&room) || by_tag) && on_floor {
            intent.rooms.push(room.id.clone());
        }
    }
    let mut vocabulary: Vec<&str> = Vec::new();
    for node in graph.rooms().chain(graph.objects()) {
        for a in &node.affordances {
            if !vocabulary.contains(&a.as_str()) {
                vocabulary.push(a);
            }
        }
    }
    // Words inside a room's or a longer category's name name that, not an action:
    // "the laundry room" is no laundry to do, "the watering can" nothing to water.
    let mut named = vec![false; words.len()];
    let names_of = graph.rooms().map(|r| r.tag.as_str()).chain(
        graph
            .objects()
            .map(|o| o.tag.as_str())
            .filter(|t| t.contains(' ')),
    );
    for name in names_of {
        let len = name.split_whitespace().count();
        for at in occurrences(&words, name) {
            named[at..at + len].iter_mut().for_each(|n| *n = true);
        }
    }
    let mut said: Vec<(usize, &str)> = Vec::new();
    for affordance in vocabulary {
        let at = words.iter().zip(&named).position(|(w, &in_name)| {
            !in_name
                && (inflects(w, affordance)
                    || AFFORDANCE_KEYWORDS
                        .iter()
                        .any(|&(key, a)| a == affordance && inflects(w, key)))
        });
        if let Some(at) = at {
            said.push((at, affordance));
        }
    }
    // In the order the sub-task says them: the first is usually its verb.
    said.sort_by_key(|&(at, _)| at);
    intent.affordances = said.into_iter().map(|(_, a)| a.to_owned()).collect();
    intent
}

/// The lower-case words of `text`, "work out" joined into "workout".
fn words_of(text: &str) -> Vec<String> {
    let mut words: Vec<String> = Vec::new();
    for w in text
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
    {
        if w == "out" && words.last().is_some_and(|l| l == "work") {
            words.pop();
            words.push("workout".to_owned());
        } else {
            words.push(w);
        }
    }
    words
}

/// The object categories of `graph` that `words` name, in graph order: whole categories,
/// and the categories ending in a category word that no longer named category covers.
fn named_tags(words: &[String], graph: &SceneGraph) -> Vec<String> {
    let mut tags: Vec<&str> = Vec::new();
    for object in graph.objects() {
        if !tags.contains(&object.tag.as_str()) {
            tags.push(&object.tag);
        }
    }
    // Word positions inside a named category of two or more words.
    let mut qualified = vec![false; words.len()];
    for tag in tags.iter().filter(|t| t.contains(' ')) {
        for at in occurrences(words, tag) {
            let len = tag.split_whitespace().count();
            qualified[at..at + len].iter_mut().for_each(|q| *q = true);
        }
    }
    let head_named = |tag: &str| {
        let head = tag.split_whitespace().last().unwrap_or(tag);
        words
            .iter()
            .zip(&qualified)
            .any(|(w, &q)| !q && plural_of(w, head))
    };
    let free = |tag: &str| {
        // An occurrence not inside a longer named category ("bowl" in "key bowl").
        let len = tag.split_whitespace().count();
        occurrences(words, tag)
            .into_iter()
            .any(|at| len > 1 || !qualified[at..at + len].iter().all(|&q| q))
    };
    tags.into_iter()
        .filter(|t| free(t) || head_named(t))
        .map(str::to_owned)
        .collect()
}

/// The floors of `graph` that `words` name (see [`search_intent`]).
fn named_floors(words: &[String], graph: &SceneGraph) -> Vec<String> {
    let mut floors: Vec<&Node> = graph.floors().collect();
    floors.sort_by(|a, b| a.position[2].total_cmp(&b.position[2]));
    let said = |phrase: &str| !occurrences(words, phrase).is_empty();
    let pick = |i: usize| floors.get(i).map(|f| f.id.clone());
    let relative = if floors.len() < 2 {
        None
    } else if said("top floor") || said("upstairs") || said("upper floor") {
        pick(floors.len() - 1)
    } else if said("ground floor") || said("downstairs") || said("bottom floor") {
        pick(0)
    } else if said("middle floor") && floors.len() >= 3 {
        pick(floors.len() / 2)
    } else {
        None
    };
    if let Some(f) = relative {
        return vec![f];
    }
    floors
        .iter()
        .filter(|f| said(&f.id.replace('_', " ")))
        .map(|f| f.id.clone())
        .collect()
}

/// Where the words of `name` start in `words` (the last one possibly plural).
fn occurrences(words: &[String], name: &str) -> Vec<usize> {
    let name: Vec<String> = name.split_whitespace().map(str::to_lowercase).collect();
    if name.is_empty() || name.len() > words.len() {
        return Vec::new();
    }
    let last = name.len() - 1;
    words
        .windows(name.len())
        .enumerate()
        .filter(|(_, w)| w[..last] == name[..last] && plural_of(&w[last], &name[last]))
        .map(|(i, _)| i)
        .collect()
}

/// Whether the words of `name` appear consecutively in `words`, the last possibly plural.
fn names(words: &[String], name: &str) -> bool {
    !occurrences(words, name).is_empty()
}

/// Whether `word` is `base` or its plural ("-s", "-es").
fn plural_of(word: &str, base: &str) -> bool {
    word == base
        || word
            .strip_prefix(base)
            .is_some_and(|rest| rest == "s" || rest == "es")
}

/// Whether `word` is `base` or an inflection of it ("-s", "-es", "-ed", "-d", "-ing").
fn inflects(word: &str, base: &str) -> bool {
    plural_of(word, base)
        || word
            .strip_prefix(base)
            .is_some_and(|rest| matches!(rest, "ed" | "d" | "ing"))
        || base
            .strip_suffix('e')
            .and_then(|stem| word.strip_prefix(stem))
            .is_some_and(|rest| rest == "ing")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(instruction: &str, expected: &[&str]) {
        assert_eq!(decompose(instruction), expected, "for {instruction:?}");
    }

    #[test]
    fn sequence_markers_split_and_reasons_stay_attached() {
        check(
            "wash hands since hands are dirty and then rest because I lack sleep",
            &[
                "wash hands since hands are dirty",
                "rest because I lack sleep",
            ],
        );
        check(
            "go to the kitchen sink, then to the bedroom",
            &["go to the kitchen sink", "to the bedroom"],
        );
        check(
            "Go to the kitchen then wash the dishes",
            &["Go to the kitchen", "wash the dishes"],
        );
        check(
            "fetch the remote; turn on the TV",
            &["fetch the remote", "turn on the TV"],
        );
        check(
            "Open the fridge. After that, take out the milk and finally close it.",
            &["Open the fridge", "take out the milk", "close it"],
        );
        check(
            "first water the plant, afterwards sit on the sofa",
            &["water the plant", "sit on the sofa"],
        );
        check(
            "please go to the study, pick up the book and bring it to the bedroom",
            &[
                "go to the study",
                "pick up the book",
                "bring it to the bedroom",
            ],
        );
    }

    #[test]
    fn and_between_nouns_and_inside_reasons_does_not_split() {
        check(
            "bring the salt and pepper to the table",
            &["bring the salt and pepper to the table"],
        );
        check(
            "rest because I am tired and sleep badly",
            &["rest because I am tired and sleep badly"],
        );
        check(
            "since it is late, go to bed",
            &["since it is late, go to bed"],
        );
        check(
            "rest because I am tired, and wash the cup",
            &["rest because I am tired", "wash the cup"],
        );
    }

    #[test]
    fn empty_pieces_are_dropped_and_the_count_is_capped() {
        check("", &[]);
        check("  then ,  and then . ", &[]);
        check("— … 🙂", &[]);
        check("wash the cup, then — ", &["wash the cup"]);
        check("sit.", &["sit"]);
        let long = "a1 then a2 then a3 then a4 then a5 then a6 then a7 then a8 then a9 then a10";
        let out = decompose(long);
        assert_eq!(out.len(), MAX_SUBTASKS);
        assert_eq!(out[..7], ["a1", "a2", "a3", "a4", "a5", "a6", "a7"]);
        assert_eq!(out[7], "a8, then a9, then a10");
    }

    #[test]
    fn inflections_and_plurals() {
        assert!(plural_of("dishes", "dish"));
        assert!(plural_of("cups", "cup"));
        assert!(!plural_of("cupboard", "cup"));
        assert!(inflects("washing", "wash"));
        assert!(inflects("bathing", "bathe"));
        assert!(inflects("played", "play"));
        assert!(!inflects("washer", "wash"));
    }
}

//! The offline reasoner's sub-task decomposition.
//!
//! GCOT (Section IV-B of the SERP paper) first splits an instruction into sub-tasks and
//! retrieves graph elements for each. With a language model the split is the model's;
//! without one (offline, or as a fallback) [`decompose`] splits deterministically on the
//! words that mark a sequence; [`crate::intent`] then says what each sub-task names.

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

/// `text` as its main clause and its reason clause: "find somewhere to sit because your
/// legs are tired" asks for a seat, not a bed.
pub(crate) fn clauses(text: &str) -> (String, String) {
    let words: Vec<&str> = text.split_whitespace().collect();
    let at = words
        .iter()
        .position(|w| REASON_WORDS.contains(&bare(w).as_str()));
    match at {
        None => (words.join(" "), String::new()),
        // "since lunch has gone cold, warm up the leftovers": the reason ends at the comma.
        Some(0) => match words.iter().position(|w| w.ends_with(',')) {
            Some(comma) => (words[comma + 1..].join(" "), words[..=comma].join(" ")),
            None => (words.join(" "), String::new()),
        },
        Some(i) => (words[..i].join(" "), words[i..].join(" ")),
    }
}

/// `word` lower-cased, without punctuation at either end.
fn bare(word: &str) -> String {
    word.trim_matches(|c: char| !c.is_alphanumeric())
        .to_lowercase()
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
    fn a_reason_is_split_from_what_is_asked_wherever_it_stands() {
        let split = |t: &str| clauses(t);
        assert_eq!(
            split("find somewhere to sit because your legs are tired"),
            (
                "find somewhere to sit".to_owned(),
                "because your legs are tired".to_owned()
            )
        );
        assert_eq!(
            split("since lunch has gone cold, warm up the leftovers"),
            (
                "warm up the leftovers".to_owned(),
                "since lunch has gone cold,".to_owned()
            )
        );
        assert_eq!(
            split("take a nap"),
            ("take a nap".to_owned(), String::new())
        );
    }
}

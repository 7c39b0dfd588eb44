//! How the labels of real scene graphs are read as words.
//!
//! Scene-graph builders (HOV-SG, ConceptGraphs, detectors trained on COCO or ScanNet)
//! label objects and rooms in their own spelling: `potted_plant`, `TvMonitor`,
//! `refrigerator` where a person says "fridge". This module turns a label into the words a
//! person would use ([`label_words`]) and lists the other names people give the same
//! household thing ([`names_of`]), from a small table of common household labels. The
//! table maps labels to labels only — never a task or a need to an object — so what it
//! knows holds for any house and any wording.

/// Groups of names for one household thing, the usual label first. A name matches whole
/// words, so "bath" here never matches inside "bathroom".
const SYNONYMS: &[&[&str]] = &[
    &["refrigerator", "fridge", "fridge freezer"],
    &["sofa", "couch", "settee"],
    &["television", "tv", "tv monitor", "telly"],
    &[
        "trash can",
        "bin",
        "garbage can",
        "garbage bin",
        "trash bin",
        "waste bin",
        "wastebasket",
        "rubbish bin",
        "dustbin",
    ],
    &["cabinet", "cupboard"],
    &["nightstand", "bedside table", "night table"],
    &["bookshelf", "bookcase", "book shelf"],
    &["wardrobe", "closet"],
    &["dresser", "chest of drawers"],
    &["sink", "washbasin", "wash basin", "basin"],
    &["bathtub", "tub", "bath tub"],
    &["toilet", "wc", "lavatory"],
    &["cup", "mug"],
    &[
        "potted plant",
        "houseplant",
        "house plant",
        "plant",
        "pot plant",
    ],
    &["rug", "carpet"],
    &["side table", "end table"],
    &["microwave", "microwave oven"],
    &["stove", "cooker", "hob", "cooktop"],
    &["computer", "pc", "desktop computer"],
    &["remote control", "remote"],
    &["laundry basket", "hamper", "laundry hamper"],
    &["washing machine", "washer"],
    &["tumble dryer", "dryer", "clothes dryer"],
    &["bicycle", "bike"],
    &["car", "automobile"],
    &["office chair", "desk chair", "swivel chair"],
    &["towel rail", "towel rack", "towel bar"],
    &["coat rack", "coat stand"],
    &["painting", "picture", "artwork"],
    &["alarm clock", "clock"],
    &["speaker", "loudspeaker"],
    &["game console", "games console", "video game console"],
    &["teddy bear", "teddy", "stuffed animal"],
    &["cell phone", "mobile phone", "phone", "cellphone"],
    &["coffee machine", "coffee maker", "espresso machine"],
    &["exercise bike", "stationary bike"],
    &["dumbbell", "hand weight"],
    &["lamp", "light"],
    // Rooms.
    &["living room", "lounge", "sitting room", "family room"],
    &["bathroom", "washroom", "restroom"],
    &["hallway", "hall", "corridor"],
    &["entrance hall", "entryway", "foyer", "entrance"],
    &["laundry room", "utility room"],
    &["playroom", "play room", "nursery"],
    &["gym", "home gym", "fitness room"],
    &["home cinema", "home theater", "home theatre", "media room"],
    &["study", "home office", "office"],
];

/// The words of a label as a person writes them: `snake_case`, `kebab-case` and
/// `CamelCase` split, lower-case, single spaces, numbers dropped (`chair_2` is a chair).
pub fn label_words(label: &str) -> String {
    let mut spaced = String::with_capacity(label.len() + 4);
    let mut previous: Option<char> = None;
    for c in label.chars() {
        let boundary = c.is_uppercase() && previous.is_some_and(char::is_lowercase);
        if boundary {
            spaced.push(' ');
        }
        spaced.push(if c.is_alphanumeric() { c } else { ' ' });
        previous = Some(c);
    }
    spaced
        .split_whitespace()
        .filter(|w| !w.chars().all(|c| c.is_ascii_digit()))
        .map(str::to_lowercase)
        .collect::<Vec<_>>()
        .join(" ")
}

/// Every name of the thing labelled `label` (in [`label_words`] form, the label's own
/// words first): the label, and for a synonym group whose member is the label or ends
/// it ("kitchen cabinet" ends in "cabinet"), the label with that member swapped for each
/// other name ("kitchen cupboard").
pub fn names_of(label: &str) -> Vec<String> {
    let words = label_words(label);
    let mut names = vec![words.clone()];
    for group in SYNONYMS {
        for member in group.iter() {
            let Some(stem) = strip_words_suffix(&words, member) else {
                continue;
            };
            for other in group.iter().filter(|o| *o != member) {
                let name = format!("{stem}{other}");
                if !names.contains(&name) {
                    names.push(name);
                }
            }
        }
    }
    names
}

/// `words` without its last whole words `suffix` (what precedes them, with its trailing
/// space), or `None` when `words` does not end with them.
fn strip_words_suffix<'a>(words: &'a str, suffix: &str) -> Option<&'a str> {
    let stem = words.strip_suffix(suffix)?;
    (stem.is_empty() || stem.ends_with(' ')).then_some(stem)
}

/// `word` in the singular, for the plural forms household labels take ("shelves" →
/// "shelf", "dishes" → "dish", "bodies" → "body", "cups" → "cup"); other words unchanged.
pub fn singular(word: &str) -> String {
    let irregular = [
        ("shelves", "shelf"),
        ("knives", "knife"),
        ("people", "person"),
    ];
    if let Some((_, s)) = irregular.iter().find(|(p, _)| *p == word) {
        return (*s).to_owned();
    }
    if let Some(stem) = word.strip_suffix("ies")
        && stem.len() > 1
    {
        return format!("{stem}y");
    }
    for ending in ["ches", "shes", "sses", "xes"] {
        if word.ends_with(ending) {
            return word[..word.len() - 2].to_owned();
        }
    }
    match word.strip_suffix('s') {
        Some(stem) if stem.len() > 2 && !stem.ends_with('s') && !stem.ends_with('u') => {
            stem.to_owned()
        }
        _ => word.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_split_into_words() {
        assert_eq!(label_words("potted_plant"), "potted plant");
        assert_eq!(label_words("TvMonitor"), "tv monitor");
        assert_eq!(label_words("dining-table"), "dining table");
        assert_eq!(label_words("  Chair_2 "), "chair");
        assert_eq!(label_words("sofa"), "sofa");
    }

    #[test]
    fn names_include_synonyms_of_the_label_and_of_its_head() {
        let fridge = names_of("refrigerator");
        assert!(fridge.contains(&"fridge".to_owned()), "{fridge:?}");
        let cabinet = names_of("kitchen_cabinet");
        assert_eq!(cabinet[0], "kitchen cabinet");
        assert!(
            cabinet.contains(&"kitchen cupboard".to_owned()),
            "{cabinet:?}"
        );
        // "bath" inside "bathroom" is no bathtub.
        assert!(!names_of("bathroom").iter().any(|n| n.contains("tub")));
        assert_eq!(names_of("basketball"), ["basketball"]);
    }

    #[test]
    fn plurals_become_singular() {
        for (plural, one) in [
            ("cups", "cup"),
            ("dishes", "dish"),
            ("shelves", "shelf"),
            ("bodies", "body"),
            ("glasses", "glass"),
            ("boxes", "box"),
            ("glass", "glass"),
            ("bus", "bus"),
        ] {
            assert_eq!(singular(plural), one, "{plural}");
        }
    }
}

//! Which worlds to run: `--worlds` specs such as `0-299`, `0,6,12` or `0-5,10,20-22`.

use super::data::WORLDS;
use std::fmt;

/// A `--worlds` spec that cannot be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpecError {
    /// The part of the spec at fault.
    pub part: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "worlds {:?}: {}", self.part, self.message)
    }
}

impl std::error::Error for SpecError {}

/// The worlds of `spec`: comma-separated indices and inclusive ranges `a-b`, each in
/// 0..[`WORLDS`], sorted, every world once. Refuses empty parts, reversed ranges,
/// repeated worlds and anything that is not a number.
pub fn parse(spec: &str) -> Result<Vec<usize>, SpecError> {
    let mut worlds = Vec::new();
    for part in spec.split(',').map(str::trim) {
        let error = |message: &str| SpecError {
            part: part.to_owned(),
            message: message.to_owned(),
        };
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (index(a.trim(), part)?, index(b.trim(), part)?),
            None => {
                let w = index(part, part)?;
                (w, w)
            }
        };
        if lo > hi {
            return Err(error("a range must not run backwards"));
        }
        for w in lo..=hi {
            if worlds.contains(&w) {
                return Err(error(&format!("world {w} is given twice")));
            }
            worlds.push(w);
        }
    }
    worlds.sort_unstable();
    Ok(worlds)
}

/// One world index of `part`.
fn index(text: &str, part: &str) -> Result<usize, SpecError> {
    let error = |message: String| SpecError {
        part: part.to_owned(),
        message,
    };
    if text.is_empty() {
        return Err(error("empty".into()));
    }
    let w = text
        .parse::<usize>()
        .map_err(|_| error(format!("{text:?} is not a world index")))?;
    if w >= WORLDS {
        return Err(error(format!("world {w} is not in 0..{WORLDS}")));
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_lists_give_sorted_worlds() {
        assert_eq!(parse("0-299").unwrap().len(), 300);
        assert_eq!(parse("12,0,6").unwrap(), vec![0, 6, 12]);
        assert_eq!(parse("3-5, 9").unwrap(), vec![3, 4, 5, 9]);
        assert_eq!(parse("7-7").unwrap(), vec![7]);
    }

    #[test]
    fn bad_specs_say_which_part_and_why() {
        let e = |s: &str| parse(s).unwrap_err().to_string();
        assert_eq!(e(""), "worlds \"\": empty");
        assert_eq!(e("1,,2"), "worlds \"\": empty");
        assert_eq!(e("5-2"), "worlds \"5-2\": a range must not run backwards");
        assert_eq!(e("300"), "worlds \"300\": world 300 is not in 0..300");
        assert_eq!(e("0-300"), "worlds \"0-300\": world 300 is not in 0..300");
        assert_eq!(e("a"), "worlds \"a\": \"a\" is not a world index");
        assert_eq!(e("-3"), "worlds \"-3\": empty");
        assert_eq!(e("1-2-3"), "worlds \"1-2-3\": \"2-3\" is not a world index");
        assert_eq!(e("4,2-5"), "worlds \"2-5\": world 4 is given twice");
    }
}

//! [`parse_json_reply`]: a typed value out of a model's reply text.

use crate::error::{LlmError, snippet};
use serde::de::DeserializeOwned;

/// Parses `content` as one JSON value of type `T`, tolerating surrounding whitespace and a
/// Markdown code fence (```` ```json … ``` ````), which models in `json_object` mode like to
/// add. Errors are [`LlmError::Content`] naming the JSON path of the offending value.
pub fn parse_json_reply<T: DeserializeOwned>(content: &str) -> Result<T, LlmError> {
    let text = unfence(content);
    let mut de = serde_json::Deserializer::from_str(text);
    let error = |path: String, e: serde_json::Error| LlmError::Content {
        path,
        message: e.to_string(),
        content: snippet(content),
    };
    let value = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| error(e.path().to_string(), e.into_inner()))?;
    de.end().map_err(|e| error(".".to_string(), e))?;
    Ok(value)
}

/// The text inside a Markdown code fence, or the trimmed text when there is none.
fn unfence(content: &str) -> &str {
    let text = content.trim();
    let Some(rest) = text.strip_prefix("```") else {
        return text;
    };
    // Drop the info string (`json`) up to the end of the fence's first line.
    let body = rest.split_once('\n').map_or("", |(_, body)| body);
    body.trim_end().strip_suffix("```").unwrap_or(body).trim()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Reply {
        eta: f64,
        inner: Inner,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    struct Inner {
        reason: String,
    }

    const GOOD: Reply = Reply {
        eta: 2.0,
        inner: Inner {
            reason: String::new(),
        },
    };

    #[test]
    fn fences_and_whitespace_are_tolerated() {
        let plain = r#"{"eta": 2.0, "inner": {"reason": ""}}"#;
        for text in [
            plain.to_string(),
            format!("\n  {plain}\n"),
            format!("```json\n{plain}\n```"),
            format!("```\n{plain}\n```\n"),
        ] {
            assert_eq!(parse_json_reply::<Reply>(&text).unwrap(), GOOD, "{text}");
        }
    }

    #[test]
    fn errors_name_the_json_path() {
        let wrong = r#"{"eta": 2.0, "inner": {"reason": 3}}"#;
        match parse_json_reply::<Reply>(wrong).unwrap_err() {
            LlmError::Content { path, message, .. } => {
                assert_eq!(path, "inner.reason");
                assert!(message.contains("expected a string"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let missing = parse_json_reply::<Reply>(r#"{"inner": {"reason": ""}}"#).unwrap_err();
        assert!(
            missing.to_string().contains("missing field `eta`"),
            "{missing}"
        );
        let trailing = parse_json_reply::<Reply>(r#"{"eta": 2.0, "inner": {"reason": ""}} x"#);
        assert!(trailing.unwrap_err().to_string().contains("trailing"));
        let not_json = parse_json_reply::<Reply>("Sure! Here you go.").unwrap_err();
        assert!(not_json.to_string().contains("Sure!"), "{not_json}");
    }
}

//! [`LlmError`]: everything that can go wrong asking a chat model.

use crate::chat::Usage;
use std::fmt;

/// Longest excerpt of a reply body or content kept in an error, in bytes.
pub const SNIPPET_LEN: usize = 200;

/// Why a chat model gave no usable answer. Messages name what was wrong and carry a short
/// excerpt of what the server sent.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LlmError {
    /// The settings cannot make a client (bad base URL, zero timeout, TLS set-up).
    Config(String),
    /// The server could not be reached or did not answer in time, after `attempts` tries.
    Transport {
        /// What failed (reqwest's message; never the API key).
        message: String,
        /// Whether it was a timeout.
        timeout: bool,
        /// HTTP attempts made.
        attempts: u32,
    },
    /// The server answered with an error status (after `attempts` tries when retryable).
    Status {
        /// HTTP status code.
        status: u16,
        /// Start of the response body.
        body: String,
        /// HTTP attempts made.
        attempts: u32,
    },
    /// A 2xx reply that is not a chat completion.
    Malformed {
        /// What is wrong, with the JSON path where it applies.
        what: String,
        /// Start of the response body.
        body: String,
    },
    /// The model refused to answer (`message.refusal`).
    Refusal(String),
    /// The reply was cut off at the request's `max_tokens` (`finish_reason: "length"`), so
    /// it is no answer, however it reads. Not retried: the same request would be cut again.
    Truncated {
        /// Tokens the call used, as the server counted them (zero when it sent no `usage`).
        usage: Usage,
        /// Start of the cut content.
        content: String,
    },
    /// The reply's content is not the JSON value asked for.
    Content {
        /// JSON path of the offending value (`.` for the whole value).
        path: String,
        /// What is wrong there.
        message: String,
        /// Start of the content.
        content: String,
    },
}

impl fmt::Display for LlmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LlmError::Config(why) => write!(f, "chat model settings: {why}"),
            LlmError::Transport {
                message,
                timeout,
                attempts,
            } => {
                let what = if *timeout { "timed out" } else { "failed" };
                write!(f, "request {what} after {attempts} attempt(s): {message}")
            }
            LlmError::Status {
                status,
                body,
                attempts,
            } => write!(f, "HTTP {status} after {attempts} attempt(s): {body}"),
            LlmError::Malformed { what, body } => {
                write!(f, "malformed chat completion: {what}; body: {body}")
            }
            LlmError::Refusal(text) => write!(f, "the model refused: {text}"),
            LlmError::Truncated { usage, content } => write!(
                f,
                "the reply was cut off at max_tokens ({} tokens); content: {content}",
                usage.completion_tokens
            ),
            LlmError::Content {
                path,
                message,
                content,
            } => write!(
                f,
                "reply content at `{path}`: {message}; content: {content}"
            ),
        }
    }
}

impl std::error::Error for LlmError {}

/// `text` cut to at most [`SNIPPET_LEN`] bytes at a character boundary, `…` marking a cut.
pub(crate) fn snippet(text: &str) -> String {
    if text.len() <= SNIPPET_LEN {
        return text.to_string();
    }
    let mut end = SNIPPET_LEN;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &text[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snippets_cut_at_a_character_boundary() {
        assert_eq!(snippet("short"), "short");
        let long = "é".repeat(SNIPPET_LEN);
        let cut = snippet(&long);
        assert!(cut.ends_with('…') && cut.len() <= SNIPPET_LEN + '…'.len_utf8());
    }
}

//! The Chat Completions wire format: the request body and the parse of a reply body.

use crate::chat::{ChatRequest, ResponseFormat, Usage};
use crate::error::{LlmError, snippet};
use base64::Engine;
use serde::Deserialize;
use serde_json::{Value, json};

/// The request body for `request` asking for `format`. In [`ResponseFormat::JsonObject`]
/// the schema goes into the system message instead (OpenAI also requires the word "JSON" in
/// the messages for that mode).
pub(crate) fn request_body(model: &str, request: &ChatRequest, format: ResponseFormat) -> Value {
    let mut system = request.system.clone();
    if let (ResponseFormat::JsonObject, Some(schema)) = (format, &request.schema) {
        system.push_str(&format!(
            "\n\nReply with one JSON object only, no other text, following this JSON schema: {}",
            schema.schema
        ));
    }
    let user = match &request.image_png {
        None => Value::String(request.user.clone()),
        Some(png) => {
            let data = base64::engine::general_purpose::STANDARD.encode(png);
            let url = format!("data:image/png;base64,{data}");
            json!([
                {"type": "text", "text": request.user},
                {"type": "image_url", "image_url": {"url": url}},
            ])
        }
    };
    let mut body = json!({
        "model": model,
        "messages": [
            {"role": "system", "content": system},
            {"role": "user", "content": user},
        ],
        "max_tokens": request.max_tokens,
        "temperature": request.temperature,
    });
    let response_format = match (format, &request.schema) {
        (ResponseFormat::JsonSchema, Some(s)) => Some(json!({
            "type": "json_schema",
            "json_schema": {"name": s.name, "schema": s.schema, "strict": true},
        })),
        (ResponseFormat::JsonObject, _) => Some(json!({"type": "json_object"})),
        _ => None,
    };
    if let Some(rf) = response_format {
        body["response_format"] = rf;
    }
    body
}

/// Whether an error reply says the server does not support `json_schema` response formats.
pub(crate) fn rejects_json_schema(status: u16, body: &str) -> bool {
    let body = body.to_ascii_lowercase();
    matches!(status, 400 | 422 | 501)
        && (body.contains("response_format") || body.contains("json_schema"))
}

#[derive(Deserialize)]
struct Reply {
    choices: Vec<Choice>,
    usage: Option<WireUsage>,
}

#[derive(Deserialize)]
struct Choice {
    message: Message,
    finish_reason: Option<String>,
}

#[derive(Deserialize)]
struct Message {
    content: Option<String>,
    refusal: Option<String>,
}

#[derive(Deserialize)]
struct WireUsage {
    prompt_tokens: u64,
    completion_tokens: u64,
}

/// The content and usage of a 2xx reply body. A missing `usage` (some local servers) counts
/// as zero tokens; a reply cut off at `max_tokens` is [`LlmError::Truncated`]; anything else
/// missing or mistyped is [`LlmError::Malformed`].
pub(crate) fn parse_reply(body: &str) -> Result<(String, Usage), LlmError> {
    let malformed = |what: String| LlmError::Malformed {
        what,
        body: snippet(body),
    };
    let mut de = serde_json::Deserializer::from_str(body);
    let reply: Reply = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| malformed(format!("at `{}`: {}", e.path(), e.inner())))?;
    let Some(choice) = reply.choices.into_iter().next() else {
        return Err(malformed("`choices` is empty".to_string()));
    };
    if let Some(text) = choice.message.refusal {
        return Err(LlmError::Refusal(snippet(&text)));
    }
    let Some(content) = choice.message.content else {
        return Err(malformed(
            "`choices[0].message.content` is null".to_string(),
        ));
    };
    let usage = reply.usage.map_or(Usage::default(), |u| Usage {
        prompt_tokens: u.prompt_tokens,
        completion_tokens: u.completion_tokens,
    });
    if choice.finish_reason.as_deref() == Some("length") {
        return Err(LlmError::Truncated {
            usage,
            content: snippet(&content),
        });
    }
    Ok((content, usage))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chat::ReplySchema;

    fn request() -> ChatRequest {
        ChatRequest {
            system: "You tune a planner.".to_string(),
            user: "It is stuck.".to_string(),
            image_png: None,
            schema: Some(ReplySchema {
                name: "advice".to_string(),
                schema: json!({"type": "object"}),
            }),
            max_tokens: 300,
            temperature: 0.2,
        }
    }

    #[test]
    fn the_body_carries_the_requested_format() {
        let r = request();
        let b = request_body("m", &r, ResponseFormat::JsonSchema);
        assert_eq!(b["response_format"]["json_schema"]["strict"], true);
        assert_eq!(b["messages"][0]["content"], "You tune a planner.");
        let b = request_body("m", &r, ResponseFormat::JsonObject);
        assert_eq!(b["response_format"], json!({"type": "json_object"}));
        let system = b["messages"][0]["content"].as_str().unwrap();
        assert!(
            system.contains("JSON schema: {\"type\":\"object\"}"),
            "{system}"
        );
        let b = request_body("m", &r, ResponseFormat::Text);
        assert!(b.get("response_format").is_none());
    }

    #[test]
    fn json_schema_rejections_are_recognised() {
        let body = r#"{"error":{"message":"Invalid parameter: 'response_format' of type 'json_schema' is not supported with this model."}}"#;
        assert!(rejects_json_schema(400, body));
        assert!(!rejects_json_schema(400, r#"{"error":"bad max_tokens"}"#));
        assert!(!rejects_json_schema(500, body));
    }

    #[test]
    fn reply_shapes_are_checked() {
        let ok = r#"{"choices":[{"message":{"content":"hi"}}]}"#;
        assert_eq!(
            parse_reply(ok).unwrap(),
            ("hi".to_string(), Usage::default())
        );
        let cut = r#"{"choices":[{"message":{"content":"{\"a\""},"finish_reason":"length"}],
            "usage":{"prompt_tokens":9,"completion_tokens":3}}"#;
        assert_eq!(
            parse_reply(cut).unwrap_err(),
            LlmError::Truncated {
                usage: Usage {
                    prompt_tokens: 9,
                    completion_tokens: 3
                },
                content: r#"{"a""#.to_string()
            }
        );
        let err = parse_reply(r#"{"choices":[{"message":{"content":7}}]}"#).unwrap_err();
        assert!(
            err.to_string().contains("choices[0].message.content"),
            "{err}"
        );
    }
}

//! A scripted HTTP/1.1 server on 127.0.0.1 for tests of chat-model clients (cargo feature
//! `loopback`).
//!
//! [`LoopbackServer::start`] binds an ephemeral port and answers each request with the next
//! [`ScriptedResponse`] of its script (after the response's delay, for timeout tests), closing
//! the connection after every reply; once the script is used up it answers 500. Every request
//! is recorded ([`RecordedRequest`]: method, path, headers, body) so tests can assert the exact
//! wire format. Request bodies must come with a `Content-Length` (reqwest's JSON bodies do).
//! [`chat_completion`], [`cut_off`] and [`refusal`] build exact OpenAI `chat.completion`
//! reply bodies.

use crate::chat::Usage;
use serde_json::{Value, json};
use std::collections::VecDeque;
use std::io::{self, BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// How long a connection may take to deliver its request before the server gives up on it.
const READ_TIMEOUT: Duration = Duration::from_secs(10);

/// One reply of the script.
#[derive(Clone, Debug, PartialEq)]
pub struct ScriptedResponse {
    /// HTTP status code.
    pub status: u16,
    /// Extra headers (`Content-Length` and `Connection: close` are always sent).
    pub headers: Vec<(String, String)>,
    /// The body, sent as is.
    pub body: String,
    /// Wait before answering (for client timeouts).
    pub delay: Duration,
}

impl ScriptedResponse {
    /// `status` with a JSON body.
    pub fn json(status: u16, body: &Value) -> Self {
        ScriptedResponse::text(status, &body.to_string())
            .with_header("Content-Type", "application/json")
    }

    /// `status` with this body, sent verbatim (for malformed replies).
    pub fn text(status: u16, body: &str) -> Self {
        ScriptedResponse {
            status,
            headers: Vec::new(),
            body: body.to_string(),
            delay: Duration::ZERO,
        }
    }

    /// 200 with a [`chat_completion`] whose content is `content`.
    pub fn completion(content: &str) -> Self {
        let usage = Usage {
            prompt_tokens: 120,
            completion_tokens: 40,
        };
        ScriptedResponse::json(200, &chat_completion(content, usage))
    }

    /// This reply with one more header.
    pub fn with_header(mut self, name: &str, value: &str) -> Self {
        self.headers.push((name.to_string(), value.to_string()));
        self
    }

    /// This reply, sent after `delay`.
    pub fn with_delay(mut self, delay: Duration) -> Self {
        self.delay = delay;
        self
    }
}

/// An OpenAI `chat.completion` reply body with one choice whose content is `content`.
pub fn chat_completion(content: &str, usage: Usage) -> Value {
    completion_body(json!(content), Value::Null, "stop", usage)
}

/// An OpenAI `chat.completion` reply body whose content `content` was cut off at the
/// request's `max_tokens` (`finish_reason: "length"`).
pub fn cut_off(content: &str, usage: Usage) -> Value {
    completion_body(json!(content), Value::Null, "length", usage)
}

/// An OpenAI `chat.completion` reply body in which the model refuses: `content` null,
/// `refusal` = `text`.
pub fn refusal(text: &str) -> Value {
    completion_body(Value::Null, json!(text), "stop", Usage::default())
}

fn completion_body(content: Value, refusal: Value, finish: &str, usage: Usage) -> Value {
    json!({
        "id": "chatcmpl-loopback",
        "object": "chat.completion",
        "created": 1_765_000_000,
        "model": "loopback-model",
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content, "refusal": refusal},
            "finish_reason": finish,
        }],
        "usage": {
            "prompt_tokens": usage.prompt_tokens,
            "completion_tokens": usage.completion_tokens,
            "total_tokens": usage.prompt_tokens + usage.completion_tokens,
        },
    })
}

/// One request the server received.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedRequest {
    /// `POST`, `GET` …
    pub method: String,
    /// Request target, e.g. `/v1/chat/completions`.
    pub path: String,
    /// Headers in arrival order, names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The body parsed as JSON (`Value::Null` when it is not JSON).
    pub body: Value,
}

impl RecordedRequest {
    /// The first header called `name` (any case).
    pub fn header(&self, name: &str) -> Option<&str> {
        let name = name.to_ascii_lowercase();
        self.headers
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// State shared with the connection threads.
#[derive(Default)]
struct Shared {
    script: Mutex<VecDeque<ScriptedResponse>>,
    requests: Mutex<Vec<RecordedRequest>>,
    stop: AtomicBool,
}

/// The server; stops (and frees its port) when dropped.
pub struct LoopbackServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
}

impl LoopbackServer {
    /// Starts a server on 127.0.0.1 (ephemeral port) that answers with `script`, in order.
    pub fn start(script: Vec<ScriptedResponse>) -> io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            script: Mutex::new(script.into()),
            ..Shared::default()
        });
        let state = Arc::clone(&shared);
        let acceptor = std::thread::spawn(move || {
            for stream in listener.incoming() {
                if state.stop.load(Ordering::SeqCst) {
                    break;
                }
                if let Ok(stream) = stream {
                    let state = Arc::clone(&state);
                    // Errors mean the client went away (e.g. it timed out): nothing to do.
                    std::thread::spawn(move || serve(stream, &state).ok());
                }
            }
        });
        Ok(LoopbackServer {
            addr,
            shared,
            acceptor: Some(acceptor),
        })
    }

    /// The OpenAI-style API base: `http://127.0.0.1:<port>/v1`.
    pub fn base_url(&self) -> String {
        format!("http://{}/v1", self.addr)
    }

    /// The requests received so far, in order.
    pub fn requests(&self) -> Vec<RecordedRequest> {
        lock(&self.shared.requests).clone()
    }
}

impl Drop for LoopbackServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        // Wake the acceptor so it sees the flag.
        let _ = TcpStream::connect(self.addr);
        if let Some(acceptor) = self.acceptor.take() {
            let _ = acceptor.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Reads one request, records it, answers with the next scripted reply and closes.
fn serve(stream: TcpStream, state: &Shared) -> io::Result<()> {
    stream.set_read_timeout(Some(READ_TIMEOUT))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let request = read_request(&mut reader)?;
    let reply = lock(&state.script).pop_front().unwrap_or_else(|| {
        ScriptedResponse::json(
            500,
            &json!({"error": {"message": "loopback script exhausted"}}),
        )
    });
    lock(&state.requests).push(request);
    std::thread::sleep(reply.delay);
    write_reply(stream, &reply)
}

fn read_request(reader: &mut impl BufRead) -> io::Result<RecordedRequest> {
    let bad = |what: &str| io::Error::new(io::ErrorKind::InvalidData, what.to_string());
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let mut parts = line.split_whitespace();
    let (method, path) = match (parts.next(), parts.next()) {
        (Some(m), Some(p)) => (m.to_string(), p.to_string()),
        _ => return Err(bad("no request line")),
    };
    let mut headers = Vec::new();
    loop {
        line.clear();
        if reader.read_line(&mut line)? == 0 {
            return Err(bad("connection closed in the headers"));
        }
        let header = line.trim_end();
        if header.is_empty() {
            break;
        }
        let (name, value) = header
            .split_once(':')
            .ok_or_else(|| bad("header without ':'"))?;
        headers.push((name.trim().to_ascii_lowercase(), value.trim().to_string()));
    }
    let length = headers
        .iter()
        .find(|(n, _)| n == "content-length")
        .map_or(Ok(0), |(_, v)| v.parse::<usize>())
        .map_err(|_| bad("bad Content-Length"))?;
    let mut body = vec![0; length];
    reader.read_exact(&mut body)?;
    Ok(RecordedRequest {
        method,
        path,
        headers,
        body: serde_json::from_slice(&body).unwrap_or(Value::Null),
    })
}

fn write_reply(mut stream: TcpStream, reply: &ScriptedResponse) -> io::Result<()> {
    let mut head = format!("HTTP/1.1 {} Scripted\r\n", reply.status);
    for (name, value) in &reply.headers {
        head.push_str(&format!("{name}: {value}\r\n"));
    }
    head.push_str(&format!(
        "Content-Length: {}\r\nConnection: close\r\n\r\n",
        reply.body.len()
    ));
    stream.write_all(head.as_bytes())?;
    stream.write_all(reply.body.as_bytes())?;
    stream.flush()
}
